"""robotpolish.runtime.progress: a tqdm bar on a terminal; elsewhere one line per stage, with its time."""

import io
import re
import subprocess
import sys
import time
from pathlib import Path

from robotpolish.runtime.progress import Progress, progress, stage_progress

ROOT = Path(__file__).resolve().parent.parent


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_a_bar_on_a_terminal_outside_ci(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    assert Progress(5, stream=Tty()).active
    assert not Progress(5, stream=io.StringIO()).active
    monkeypatch.setenv("CI", "true")
    assert not Progress(5, stream=Tty()).active


def test_the_bar_draws_on_one_line_and_ends_it():
    buf = io.StringIO()
    with Progress(200, "IK", stream=buf, force=True, interval=0.0) as bar:
        for k in range(0, 201, 50):
            bar(k, 200)
    out = buf.getvalue()
    assert out.endswith("\n") and out.count("\n") == 1
    last = out.split("\r")[-1]
    assert last.startswith("IK: 100%") and "200/200" in last


def test_elsewhere_a_stage_writes_one_line_with_its_time():
    buf = io.StringIO()
    with progress(10, "IK", stream=buf) as bar:
        bar(1, 10)
        time.sleep(0.25)
        for k in range(2, 11):
            bar(k, 10)
        assert not bar.active and re.fullmatch(r"IK: 0\.[23] s\n", buf.getvalue()), buf.getvalue()
    assert buf.getvalue().count("\n") == 1  # written once, at the end of the work, not again at the close
    buf = io.StringIO()
    with progress(2, "sweep", stream=buf) as bar:  # the time counts from the start, not the first report
        time.sleep(0.25)
        bar(1)
        bar(2)
    assert re.fullmatch(r"sweep: 0\.[23] s\n", buf.getvalue()), buf.getvalue()
    buf = io.StringIO()
    with progress(3, "nothing", stream=buf):
        pass
    assert buf.getvalue() == ""  # no report, no line
    buf = io.StringIO()
    with progress(10, "outputs", stream=buf) as bar:
        bar(3, 10)
        assert buf.getvalue() == ""
    assert buf.getvalue() == "outputs: 0.0 s\n"  # a stage that never reached its total: at the close


def test_a_stage_that_starts_over_writes_a_line_per_run_and_stages_follow_each_other():
    buf = io.StringIO()
    stages = stage_progress(stream=buf)
    for done in (5, 10, 2, 10):  # the IK solved twice (the corner rounding tried again)
        stages("IK", done, 10)
    stages("checks", 1, 3)
    stages("checks", 2, 3)
    stages.close()
    assert re.fullmatch(r"IK: \d\.\d s\nIK: \d\.\d s\nchecks: \d\.\d s\n", buf.getvalue()), buf.getvalue()


def test_a_plan_in_a_pipe_says_each_stage_with_its_time(tmp_path):
    """``robotpolish plan`` with stderr to a pipe (no terminal): the IK's line and the outputs' line,
    each with its time in seconds, and no bar's carriage returns."""
    run = subprocess.run([sys.executable, "-m", "robotpolish.cli", "plan", str(ROOT / "cells" / "plate.yaml"),
                          "-o", str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr
    lines = run.stderr.splitlines()
    stages = [m.groups() for m in (re.fullmatch(r"(.+): (\d+\.\d) s", s) for s in lines) if m]
    assert [name for name, _ in stages] == ["IK", "checks, analysis and outputs"], run.stderr
    assert all(0.0 <= float(t) < 120 for _, t in stages) and "\r" not in run.stderr
    assert (tmp_path / "out" / "report.json").is_file()


def test_a_report_after_the_end_writes_nothing_more():
    """The IK reports its total again once its forked half is in: no second line, no second bar."""
    for force in (False, True):
        buf = io.StringIO()
        with Progress(10, "IK", stream=buf, force=force, interval=0.0) as bar:
            bar(10, 10)
            bar(10, 10)
        assert buf.getvalue().count("\n") == 1, buf.getvalue()
