"""Build cost of N-link flexible chains: inlined against composed assembly, side by side.

Each link is a planar clamped-free beam with 3 bending modes on a revolute joint (under
gravity). For each N the script derives, generates and compiles the chain from scratch (a
fresh cache) with ``build.assembly: composed`` and, while it stays affordable, ``inline``
(the whole system as one SX graph), and prints wall time (median over the repeats), C size
and the time of one residual evaluation. The issue's target: N = 14 derived, generated and
compiled in <= 20 s.

    python benchmarks/bench_chain_build.py                 # N = 1, 2, 4, 8, 14; inline up to 4
    python benchmarks/bench_chain_build.py --n 14 --repeats 5 --inline-max 6
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np


def chain_text(n: int, assembly: str) -> str:
    lines = [f"name: chain{n}_{assembly}", "planar: true", "gravity: [0, -9.81, 0]", "bodies:"]
    for i in range(n):
        parent, at = ("ground", "[0, 0, 0]") if i == 0 else (f"l{i}", "tip")
        lines += [f"  - name: l{i+1}",
                  "    beam: {length: 0.5, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, "
                  "planes: [y], modes: 3}",
                  f"    joint: {{type: revolute, parent: {parent}, at: {at}, axis: [0, 0, 1], q0: 0.1}}"]
    lines += ["outputs:", "  energy: {kind: energy}",
              "simulation: {t_end: 0.1, n_output: 11, integrator: idas, rtol: 1.0e-6, atol: 1.0e-8}",
              f"build: {{assembly: {assembly}}}"]
    return "\n".join(lines) + "\n"


def build_once(n: int, assembly: str):
    from symflex.pipeline import build, prepare
    from symflex.run import load_model
    from symflex.pipeline import parameter_vector
    from symflex.run import initial_x
    from symflex.scene import parse_scene
    with tempfile.TemporaryDirectory() as cache:
        tic = time.perf_counter()
        prep = prepare(parse_scene(chain_text(n, assembly), "."))
        b = build(prep, Path(cache))
        wall = time.perf_counter() - tic
        c_bytes = sum(f.stat().st_size for f in b.directory.glob("*.c"))
        model = load_model(b)
        p = parameter_vector(prep, model.layout)
        x = initial_x(prep.scene, model.layout)
        z = model.consistent_z(0.0, x, p)
        k = 2000   # evaluations in one mapped call: the compiled cost, no Python per evaluation
        dae = model.function("dae").map(k)
        args = [ca.DM(a) for a in (np.zeros((1, k)), np.tile(x[:, None], k), np.tile(z[:, None], k),
                                   np.tile(p[:, None], k), np.zeros((0, k)))]   # converted once, outside the timing
        times = []
        for _ in range(5):
            tic = time.perf_counter()
            dae(*args)
            times.append((time.perf_counter() - tic) / k)
        per_eval = statistics.median(times)
        return wall, c_bytes, per_eval, b.manifest.get("jacobians")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="*", default=[1, 2, 4, 8, 14])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--inline-max", type=int, default=4, help="largest N also built inlined (it grows steeply)")
    args = ap.parse_args()
    os.environ.setdefault("SYMFLEX_QUIET", "1")
    print(f"{'N':>3} {'assembly':>9} {'build s':>9} {'C kB':>8} {'eval us':>8} {'jacobian':>18} "
          f"{'inline/composed build':>22}")
    for n in args.n:
        rows = {}
        for assembly in ("composed", "inline"):
            if assembly == "inline" and n > args.inline_max:
                continue
            runs = [build_once(n, assembly) for _ in range(args.repeats)]
            wall = statistics.median(r[0] for r in runs)
            per_eval = statistics.median(r[2] for r in runs)
            rows[assembly] = wall
            ratio = f"{wall / rows['composed']:.2f}x" if assembly == "inline" else ""
            print(f"{n:>3} {assembly:>9} {wall:9.2f} {runs[0][1] / 1e3:8.0f} {per_eval * 1e6:8.1f} "
                  f"{runs[0][3]:>18} {ratio:>22}", flush=True)


if __name__ == "__main__":
    main()
