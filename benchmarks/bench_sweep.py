"""Parameter sweep on one build: serial against parallel workers, measured side by side.

    python benchmarks/bench_sweep.py [--points 16] [--repeats 3]

The flexible slider-crank (examples/flexible_slider_crank.yaml: a loop-closed mechanism with a
flexible rod, about a tenth of a second of IDAS per point) swept over its crank speed omega from
100 to 200 rad/s. The build is made once beforehand (the sweep never rebuilds); times are medians
of the whole ``sweep_scene`` call, worker start-up included, for the serial loop, a process pool
and Dask's process scheduler (when installed), on all cores.
"""

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symflex.scene import parse_scene  # noqa: E402
from symflex.sweep import sweep_scene  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sc = parse_scene((ROOT / "examples" / "flexible_slider_crank.yaml").read_text(), ROOT / "examples")
    grid = {"omega": list(np.linspace(100.0, 200.0, args.points))}
    workers = os.cpu_count() or 1
    sweep_scene(sc, {"omega": [150.0]}, workers=1, scheduler="serial")     # the build, once
    rows = []
    schedulers = ["serial", "processes"]
    import importlib.util
    if importlib.util.find_spec("dask") is not None:
        schedulers.append("dask")
    else:
        print("(Dask not installed: pip install dask, or pip install -e '.[sweep]')")
    ref = None
    for s in schedulers:
        times = []
        for _ in range(args.repeats):
            tic = time.perf_counter()
            r = sweep_scene(sc, grid, workers=1 if s == "serial" else workers, scheduler=s)
            times.append(time.perf_counter() - tic)
        if ref is None:
            ref = r.y
        same = float(np.abs(r.y - ref).max())
        rows.append((s, statistics.median(times), sum(r.wall_s), same))
    base = rows[0][1]
    print(f"flexible slider-crank, {args.points} points over omega = 100 ... 200 rad/s, {workers} cores; "
          f"medians of {args.repeats} sweeps")
    print(f"{'scheduler':10s} {'workers':>7s} {'sweep [s]':>10s} {'sum of integrations [s]':>24s} "
          f"{'speed-up':>9s} {'max |y - serial|':>17s}")
    for s, t, integ, same in rows:
        print(f"{s:10s} {1 if s == 'serial' else workers:7d} {t:10.3f} {integ:24.3f} {base / t:8.2f}x {same:17.1e}")


if __name__ == "__main__":
    main()
