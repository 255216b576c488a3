"""Benchmark: two (or more) checkouts of robotpolish planning the same 100k-pose cell, paired.

Each checkout makes its own cell with its own ``bench_curved.make_cell(folder, "cylinder", 100_000)``
(the same scene; ``--part plate``: ``bench_plan.make_cell(folder, 100_000)``, the trochoid plate),
then the checkouts alternate A B B A ... (A B C C B A ... for three), each run a fresh interpreter
``python -c 'from robotpolish.cli import main; main(["plan", CELL, "-o", OUT])'`` with ``CI=true``,
timed inside (``plan``: the call, import included) and by this process (``cpu``: user + sys of the
run and all its children, from ``wait4``). Prints every run, the medians and the
per-pair ratios against the first checkout, with the load average before and after.

    python benchmarks/bench_paired.py --pairs 4 /path/to/checkout-A /path/to/checkout-B
    python benchmarks/bench_paired.py --pairs 4 --part plate /path/to/checkout-A /path/to/checkout-B
    python benchmarks/bench_paired.py --pairs 4 --part plate --concurrent A B   # cpu of plans run at once

``--concurrent`` starts every checkout's plan of a round at the same moment: on a VM whose speed
drifts within minutes, both then run at the same speed, and their cpu (not their wall time, which
the other plan's work lengthens) is comparable pair by pair.

Each checkout's package is byte-compiled first (``python -m compileall``), as an installed
package is: where ``PYTHONDONTWRITEBYTECODE`` is set (as on this project's VMs), every run would
otherwise compile the whole package from source, which costs a larger package more.

A checkout with a C extension (e.g. fe6bd7f's ``robotpolish/_ctext.c``) needs it built in place
first (``python setup.py build_ext --inplace`` there). The machine may be shared: compare figures
from one sitting only, CPU before wall time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_MAKE = ("import pathlib, sys; sys.path[:0] = [{root!r}, {root!r} + '/benchmarks']; "
         "import bench_curved, bench_plan; f = pathlib.Path({folder!r}); "
         "print(bench_plan.make_cell(f, {poses}) if {part!r} == 'plate' "
         "else bench_curved.make_cell(f, {part!r}, {poses}))")
_RUN = ("import sys, time; t = time.perf_counter(); from robotpolish.cli import main\n"
        "try:\n    main(['plan', {cell!r}, '-o', {out!r}])\nexcept SystemExit:\n    pass\n"
        "print('PLAN', time.perf_counter() - t, file=sys.stderr)")


def make_cell(root: Path, folder: Path, poses: int, part: str = "cylinder") -> str:
    """The checkout ``root``'s own cell of about ``poses`` tool poses, in ``folder``: ``bench_curved``'s
    ``part`` (``cylinder``, ``sphere``, ``knee2x``), or ``plate``, ``bench_plan.py``'s trochoid plate."""
    folder.mkdir(parents=True, exist_ok=True)
    code = _MAKE.format(root=str(root), folder=str(folder), poses=poses, part=part)
    out = subprocess.run([sys.executable, "-c", code],
                         capture_output=True, text=True, cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
                         check=True)
    return out.stdout.strip().splitlines()[-1]


def start(root: Path, cell: str, out: Path) -> tuple[subprocess.Popen, float]:
    """A plan of ``cell`` by the checkout ``root``, started: (the process, when)."""
    p = subprocess.Popen([sys.executable, "-c", _RUN.format(cell=cell, out=str(out))], cwd=root,
                         env={**os.environ, "PYTHONPATH": str(root), "CI": "true"},
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return p, time.perf_counter()


def finish(p: subprocess.Popen, t: float) -> tuple[float, float, float]:
    """A started plan's (wall [s], plan [s], cpu [s]), once it ends."""
    assert p.stderr is not None
    err = p.stderr.read()
    _, _, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    plan = float([line for line in err.splitlines() if line.startswith("PLAN")][-1].split()[1])
    return wall, plan, usage.ru_utime + usage.ru_stime


def run(root: Path, cell: str, out: Path) -> tuple[float, float, float]:
    """One plan of ``cell`` by the checkout ``root``: (wall [s], plan [s], cpu [s])."""
    return finish(*start(root, cell, out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkouts", nargs="+", type=Path)
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--poses", type=int, default=100_000)
    ap.add_argument("--part", default="cylinder", choices=["cylinder", "sphere", "knee2x", "plate"],
                    help="bench_curved.py's part, or plate: bench_plan.py's trochoid plate (default: cylinder)")
    ap.add_argument("--concurrent", action="store_true",
                    help="each round, every checkout's plan at the same time: compare cpu, not wall")
    args = ap.parse_args()
    roots = [c.resolve() for c in args.checkouts]
    for r in roots:  # as installed: the package's bytecode cached
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(r / "robotpolish")], check=True,
                       stdout=subprocess.DEVNULL)
    work = Path(tempfile.mkdtemp(prefix="bench_paired_"))
    cells = {r: make_cell(r, work / f"cell{k}", args.poses, args.part) for k, r in enumerate(roots)}
    order = [r for i in range(args.pairs) for r in (roots if i % 2 == 0 else roots[::-1])]
    res: dict[Path, list] = {r: [] for r in roots}
    print(f"load {os.getloadavg()}", flush=True)
    rounds = [[r] for r in order] if not args.concurrent else [roots] * args.pairs
    for group in rounds:
        started = [(r, start(r, cells[r], work / f"out{roots.index(r)}")) for r in group]
        for r, (proc, t) in started:
            w, p, c = finish(proc, t)
            res[r].append((w, p, c))
            print(f"{r.name:12s} wall {w:6.2f} plan {p:6.2f} cpu {c:6.2f} load {os.getloadavg()[0]:.1f}", flush=True)
    for r in roots:
        print(f"{r.name}: median plan {statistics.median(x[1] for x in res[r]):.2f} s, "
              f"cpu {statistics.median(x[2] for x in res[r]):.2f} s")
    for r in roots[1:]:
        print(f"{r.name} / {roots[0].name}: cpu {[round(y[2] / x[2], 3) for x, y in zip(res[roots[0]], res[r])]}, "
              f"plan {[round(y[1] / x[1], 3) for x, y in zip(res[roots[0]], res[r])]}")
    print(f"load {os.getloadavg()}")


if __name__ == "__main__":
    main()
