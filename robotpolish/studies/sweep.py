"""Many plans of one cell: cell variants, the engines that run them, and ``robotpolish sweep``.

A *variant* is the base cell's YAML with some keys replaced (:func:`variant_yaml`), written as a
cell file of its own so that any variant can be replanned alone (``robotpolish plan
OUT/cells/v003.yaml``); relative file paths of the base cell (meshes, carrier files, a robot
definition file) are made absolute.

Engines (:func:`make_engine`) run module-level functions of plain data (a cell file's path and
overrides) and return plain data (dicts of numbers and text):

- :class:`RayEngine`: Ray (the optional ``sweep`` extra: ``pip install -e ".[sweep]"``); joins the
  cluster at ``address``, or starts a local one with one worker per core and shuts it down after.
  Each task builds its own cell model from the cell file (placo and Pinocchio objects never
  leave the worker). With ``address``, robotpolish and the cell's files must exist at the same
  paths on every node.
- :class:`SerialEngine`: the same tasks one after the other in this process, with a progress bar;
  used when Ray is not installed (and says so) or when asked for.

:func:`sweep` plans the Cartesian product of ``--set KEY=V1,V2,...`` values, one checked plan per
variant, and writes ``sweep.csv``, ``sweep.json``, ``sweep.html`` (a Pareto plot of cycle time
against uniformity) and ``cells/`` (each variant's cell file).
"""

from __future__ import annotations

import base64
import copy
import csv
import itertools
import json
import logging
import os
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np
import yaml

from robotpolish.cell.loader import read_yaml
from robotpolish.errors import CellError, RobotpolishError
from robotpolish.outputs.figures import sweep_figure
from robotpolish.outputs.folder import check_output, output_dir
from robotpolish.outputs.pages import render_page
from robotpolish.pipeline import load_cell, plan
from robotpolish.runtime import heavy
from robotpolish.runtime.executors import one_blas_thread
from robotpolish.runtime.progress import progress as progress_bar

#: most variants one sweep may ask for
MAX_VARIANTS = 1000
#: metrics of report.json copied into every sweep row (those the report has)
ROW_METRICS = ("cycle_time_s", "polishing_time_s", "min_feasible_loop_time_s", "time_proportionality_error",
               "time_share_off_rate", "wear_cv", "coverage_cv", "removal_cv", "tool_wear_cv",
               "removal_mean_um", "removal_max_um", "min_collision_distance_m", "max_joint_velocity_ratio",
               "max_joint_acceleration_ratio", "max_position_error_m")
#: key paths of a cell file that name files (relative to the cell file's folder)
FILE_KEYS = ("workpiece.surface.file", "carrier.file")


# --------------------------------------------------------------------------- variants


def parse_value(text: str):
    """A ``--set`` value as YAML reads it: ``0.5`` a number, ``spade`` text, ``[1, 2]`` a list."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def split_values(text: str) -> list[str]:
    """``V1,V2,...`` split at the commas outside brackets and braces."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return [v.strip() for v in out if v.strip()]


def parse_set(text: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` (a ``--set`` argument) as ``(key, [values])``; a CellError when malformed."""
    key, eq, values = text.partition("=")
    key = key.strip()
    if not eq or not key or not values.strip():
        raise CellError(f"expected KEY=V1,V2,... (e.g. pattern.type=trochoid,spade), got {text!r}", None, "--set")
    return key, [parse_value(v) for v in split_values(values)]


def _set_key(data: dict, key: str, value) -> None:
    """Set the dotted ``key`` of ``data`` (``obstacles.0.pose``: list items by index)."""
    d = data
    *head, last = key.split(".")
    for h in head:
        if isinstance(d, list):
            d = d[int(h)]
        else:
            d = d.setdefault(h, {})
    if isinstance(d, list):
        d[int(last)] = value
    elif value is None:
        d.pop(last, None)
    else:
        d[last] = value


def _get_key(data: dict, key: str):
    d = data
    for h in key.split("."):
        if isinstance(d, list):
            d = d[int(h)] if h.isdigit() and int(h) < len(d) else None
        elif isinstance(d, dict):
            d = d.get(h)
        else:
            return None
    return d


def _absolute_files(data: dict, folder: Path) -> None:
    """Make the cell's relative file paths absolute (from ``folder``, the base cell's)."""
    def fix(value):
        if isinstance(value, str) and value and not Path(value).is_absolute():
            return str((folder / value).resolve())
        return value

    for key in FILE_KEYS:
        v = _get_key(data, key)
        if isinstance(v, str):
            _set_key(data, key, fix(v))
    model = _get_key(data, "robot.model")
    if isinstance(model, str) and (model.endswith((".yaml", ".yml")) or "/" in model or "\\" in model):
        _set_key(data, "robot.model", fix(model))
    for ob in data.get("obstacles") or []:
        if isinstance(ob, dict) and isinstance(ob.get("file"), str):
            ob["file"] = fix(ob["file"])


def cell_data(path) -> dict:
    """The base cell file's content (the safe loader's), with its file paths made absolute."""
    path = Path(path).resolve()
    data, _ = read_yaml(path)
    if not isinstance(data, dict):
        raise CellError("expected a mapping of cell keys", path)
    data = copy.deepcopy(data)
    _absolute_files(data, path.parent)
    return data


def variant_yaml(base: dict, overrides: dict, *, name: str | None = None, header: str = "") -> str:
    """The YAML text of a cell variant: ``base`` (:func:`cell_data`) with ``overrides``
    (dotted key -> value; None removes a key) replaced, and ``name`` as its name."""
    data = copy.deepcopy(base)
    for key, value in overrides.items():
        _set_key(data, key, value)
    if name is not None:
        data["name"] = name
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)
    return "".join(f"# {line}\n" for line in header.splitlines()) + text


# --------------------------------------------------------------------------- engines


class SerialEngine:
    """Runs the tasks one after the other in this process."""

    name = "serial"
    workers = 1

    def __init__(self, say: Callable[[str], None] | None = None):
        self.say = say or (lambda msg: None)

    def map(self, fn: Callable, items: list[tuple], label: str = "") -> Iterator[tuple[int, dict]]:
        """``(index, fn(*items[index]))`` as each task ends (here: in order), with a progress bar."""
        with progress_bar(len(items), label) as bar:
            for i, args in enumerate(items):
                yield i, fn(*args)
                bar(i + 1)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RayEngine:
    """Runs the tasks as Ray tasks (one CPU each) on a local cluster it starts (one worker per
    core) or on the cluster at ``address``; shuts down what it started or joined. A Ray session
    already open in this process is used as it is and left open."""

    name = "ray"

    def __init__(self, address: str | None = None, say: Callable[[str], None] | None = None,
                 num_cpus: int | None = None):
        self.ray = heavy.ray()
        self.say = say or (lambda msg: None)
        self._owned = not self.ray.is_initialized()
        if self._owned:
            t = time.perf_counter()
            options = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING,
                       "configure_logging": True}
            if address:
                self.ray.init(address=address, **options)
            else:
                self.ray.init(num_cpus=num_cpus or os.cpu_count() or 1, **options)
            self.start_seconds = time.perf_counter() - t
        else:
            self.start_seconds = 0.0
        self.workers = int(self.ray.cluster_resources().get("CPU", 1))
        where = (f"the Ray cluster at {address}" if address else "a local Ray cluster") if self._owned \
            else "the Ray session already open"
        self.say(f"engine: {where}, {self.workers} CPU"
                 + (f" (started in {self.start_seconds:.1f} s)" if self._owned else ""))

    def map(self, fn: Callable, items: list[tuple], label: str = "") -> Iterator[tuple[int, dict]]:
        """``(index, fn(*items[index]))`` as each task ends, with a progress bar over all tasks."""
        ray = self.ray
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        refs = {remote.remote(*args): i for i, args in enumerate(items)}
        pending = list(refs)
        try:
            with progress_bar(len(items), label) as bar:
                n = 0
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    for ref in done:
                        n += 1
                        bar(n)
                        yield refs[ref], ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owned and self.ray.is_initialized():
            self.ray.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def make_engine(engine: str = "auto", address: str | None = None, say: Callable[[str], None] | None = None):
    """The engine to run tasks on: ``ray`` (an error without Ray), ``serial``, or ``auto`` (Ray
    when installed, else serial, saying so). ``address`` joins a Ray cluster (needs Ray)."""
    say = say or (lambda msg: None)
    if engine not in ("auto", "ray", "serial"):
        raise RobotpolishError(f"unknown engine {engine!r}; expected auto, ray or serial")
    if engine == "serial":
        if address:
            raise RobotpolishError("--address joins a Ray cluster: it needs --engine ray or auto")
        say("engine: serial, in this process")
        return SerialEngine(say)
    try:
        heavy.ray()
    except ImportError:
        if engine == "ray" or address:
            raise RobotpolishError('Ray is not installed: pip install -e ".[sweep]" (or use --engine serial)') \
                from None
        say('engine: Ray is not installed (pip install -e ".[sweep]"): running serially in this process')
        return SerialEngine(say)
    return RayEngine(address, say)


# --------------------------------------------------------------------------- tasks (run in workers)


def _error_row(exc: BaseException) -> dict:
    if isinstance(exc, RobotpolishError):
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"error": f"internal error {type(exc).__name__}: {exc}",
            "traceback": "".join(traceback.format_exception(exc))[-4000:]}


def limit_margin_deg(Q: np.ndarray, robot) -> float:
    """The smallest distance of a joint from its position limits over ``Q`` [deg]."""
    return float(np.degrees(np.min(np.minimum(Q - robot.lower, robot.upper - Q))))


def plan_row(path: str, overrides: dict | None = None) -> dict:
    """Plan and check the cell file ``path`` (with ``overrides``) here; its figures as plain data:
    ``ok``, ``failures`` (text), the :data:`ROW_METRICS`, ``seconds``; or ``error``."""
    t = time.perf_counter()
    try:
        with one_blas_thread():
            p = plan(load_cell(path, overrides or {}))
            report = p.report
    except Exception as exc:  # noqa: BLE001 - a row that says why, not a lost sweep
        return {**_error_row(exc), "seconds": time.perf_counter() - t}
    m = report["metrics"]
    row = {"ok": bool(report["ok"]), "failures": " ".join(p.failures)}
    row.update({k: m.get(k) for k in ROW_METRICS})
    row["limit_margin_deg"] = limit_margin_deg(p.trajectory.q, p.cell_model.robot)
    row["corner_radius_mm"] = None if p.motion.corner.radius_m is None else 1e3 * p.motion.corner.radius_m
    row["seconds"] = time.perf_counter() - t
    return row


# --------------------------------------------------------------------------- sweep


@dataclass
class SweepResult:
    """:func:`sweep`'s result.

    Attributes:
        keys: the swept cell keys, in order.
        rows: one dict per variant: ``variant``, ``cell`` (its file, relative to the output
            folder), the keys' values, then :func:`plan_row`'s figures.
        engine: the engine's name (``ray`` or ``serial``), workers: its worker count.
        seconds: wall time of the plans [s] (without starting the engine).
        out: the output folder.
    """

    keys: list
    rows: list
    engine: str
    workers: int
    seconds: float
    out: Path

    @property
    def ok(self) -> int:
        return sum(bool(r.get("ok")) for r in self.rows)

    def table(self) -> str:
        """A short fixed-width table of the rows."""
        cols = ["variant", *self.keys, "ok", "cycle_time_s", "coverage_cv", "wear_cv", "min_feasible_loop_time_s"]
        text = [[str(r.get(c, "")) if not isinstance(r.get(c), float) else f"{r[c]:.4g}" for c in cols]
                for r in self.rows]
        widths = [max(len(c), *(len(t[i]) for t in text)) for i, c in enumerate(cols)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths))]
        lines += ["  ".join(v.ljust(w) for v, w in zip(t, widths)) for t in text]
        return "\n".join(lines)


def variants(sets: list[tuple[str, list]]) -> list[dict]:
    """The Cartesian product of ``[(key, values), ...]`` as override dicts, first key slowest."""
    keys = [k for k, _ in sets]
    return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in sets))]


def _label(over: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in over.items())


def _text(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_text(r.get(c)) for c in columns])


def sweep(cell_path, sets: Iterable[tuple[str, list]], out, *, engine: str = "auto", address: str | None = None,
          say: Callable[[str], None] | None = None, on_row: Callable[[dict], None] | None = None) -> SweepResult:
    """Plan and check the Cartesian product of ``sets`` (``[(key, [values])]``) of the cell file
    ``cell_path`` on an engine (:func:`make_engine`), and write ``out``: ``sweep.csv``,
    ``sweep.json``, ``sweep.html``, ``sweep.png`` and ``cells/v<NNN>.yaml``.

    Every variant is loaded and checked here first (a bad value is a CellError naming the key,
    before any engine starts).
    """
    say = say or (lambda msg: None)
    sets = list(sets)
    if not sets:
        raise CellError("nothing to sweep: give --set KEY=V1,V2,...", None, "--set")
    keys = [k for k, _ in sets]
    if len(set(keys)) != len(keys):
        raise CellError(f"a key is set twice: {keys}", None, "--set")
    over = variants(sets)
    if len(over) > MAX_VARIANTS:
        raise CellError(f"{len(over):,} variants; a sweep is at most {MAX_VARIANTS:,}", None, "--set")
    out = check_output(out)
    cell_path = Path(cell_path).resolve()
    base = cell_data(cell_path)
    base_name = str(base.get("name", cell_path.stem))
    with output_dir(out) as tmp:
        folder = tmp / "cells"
        folder.mkdir()
        rows, items = [], []
        for i, o in enumerate(over):
            name = f"v{i + 1:03d}"
            f = folder / f"{name}.yaml"
            f.write_text(variant_yaml(base, o, name=f"{base_name} [{_label(o)}]",
                                      header=f"robotpolish sweep of {cell_path}: variant {name}\n{_label(o)}"))
            try:
                load_cell(f)  # bad input stops here, before any plan
            except CellError as exc:
                key = next((k for k in o if exc.key and (exc.key == k or exc.key.startswith(k + "."))), None)
                raise CellError(f"variant {name} ({_label(o)}): {exc.reason}", None, key or exc.key) from None
            rows.append({"variant": name, "cell": f"cells/{name}.yaml", **{k: o[k] for k in keys}})
            items.append((str(f), None))
        say(f"sweep: {len(rows)} variants of {cell_path.name} ({' x '.join(str(len(v)) for _, v in sets)})")
        with make_engine(engine, address, say) as eng:
            t = time.perf_counter()
            for i, row in eng.map(plan_row, items, label="sweep"):
                rows[i].update(row)
                if isinstance(rows[i].get("error"), str):  # the cell file where it will be, not the temporary one
                    rows[i]["error"] = rows[i]["error"].replace(str(tmp), str(out))
                if on_row is not None:
                    on_row(rows[i])
            seconds = time.perf_counter() - t
            name, workers = eng.name, eng.workers
        result = SweepResult(keys, rows, name, workers, seconds, out)
        columns = ["variant", "cell", *keys, "ok", "failures", *ROW_METRICS, "limit_margin_deg", "corner_radius_mm",
                   "seconds", "error"]
        write_csv(tmp / "sweep.csv", rows, columns)
        (tmp / "sweep.json").write_text(json.dumps({"cell": str(cell_path), "keys": keys, "engine": name,
                                                    "workers": workers, "seconds": seconds, "rows": rows},
                                                   indent=1, default=_text) + "\n")
        fig = sweep_figure(rows, keys)
        (tmp / fig.name).write_bytes(fig.png)
        (tmp / "sweep.html").write_text(_sweep_html(result, cell_path, columns, fig), encoding="utf-8")
    return result


def _sweep_html(result: SweepResult, cell_path: Path, columns: list[str], fig) -> str:
    """The ``sweep.html`` page: what was swept, the Pareto figure embedded, one table row per variant
    (green when it passes every check), its cell file linked."""
    rows = []
    for r in result.rows:
        cells = []
        for c in columns:
            v = r.get(c)
            if isinstance(v, float):
                text = f"{v:.4g}" if np.isfinite(v) else ""
            else:
                text = _text(v)
            cells.append({"text": text, "href": str(v) if c == "cell" else None})
        rows.append({"css": "ok" if r.get("ok") else "bad", "cells": cells})
    return render_page("sweep.html", cell_name=cell_path.name, cell_path=str(cell_path), variants=len(result.rows),
                       keys=", ".join(result.keys), passed=result.ok, engine=result.engine, workers=result.workers,
                       seconds=result.seconds, figure_png=base64.b64encode(fig.png).decode(), figure_title=fig.title,
                       columns=columns, rows=rows)
