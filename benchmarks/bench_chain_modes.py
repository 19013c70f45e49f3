"""The fastest linearized frequency of the falling chain, by modal basis: what sets RK4's step.

    python benchmarks/bench_chain_modes.py                 # one link and the 4-link chain
    python benchmarks/bench_chain_modes.py --n 1 4 --cases clamped-free:2 pinned-free:2

For each case (ends:modes per link) the chain of bench_chain_build.chain_text is built with those link
modes, and the Jacobian of its compiled ``ode`` at the initial state is taken by central differences; the
table lists the largest |Im(lambda)| (rad/s), the two lowest nonzero ones, and the RK4 stability bound on
the step, 2.83 / omega_max. A single link on its pin (n = 1) is compared with the exact pinned-free beam:
omega_k = (beta_k L)^2 sqrt(EI / (rho A L^4)) with beta L = 3.9266, 7.0686, 10.2102.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

EI, RHO_A, L = 7.0e10 * 1.0e-9, 2700.0 * 1.0e-4, 0.5
PINNED_FREE = (3.9266, 7.0686, 10.2102)


def frequencies(n: int, ends: str, modes: int, cache: Path) -> np.ndarray:
    """|Im| of the eigenvalues of the chain's ode Jacobian at its initial state, descending."""
    from bench_chain_build import chain_text

    from symflex.pipeline import build, parameter_vector, prepare
    from symflex.run import consistent_x0, load_model
    from symflex.scene import parse_scene
    text = chain_text(n, "auto").replace("modes: 3", f"modes: {modes}").replace("clamped-free", ends)
    prep = prepare(parse_scene(text, "."), cache)
    b = build(prep, cache)
    m = load_model(b)
    p = parameter_vector(prep, m.layout)
    x = consistent_x0(prep, m, p)
    ode = m.function("ode")

    def f(xx):
        return np.array(ode(0.0, xx, [], p, [])[0]).ravel()
    h, J = 1e-7, np.zeros((x.size, x.size))
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        J[:, i] = (f(x + e) - f(x - e)) / (2 * h)
    return np.sort(np.abs(np.linalg.eigvals(J).imag))[::-1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[1, 4], help="numbers of links")
    ap.add_argument("--cases", nargs="+", default=["clamped-free:3", "clamped-free:2", "clamped-free:1",
                                                   "pinned-free:2", "pinned-free:1"], help="ends:modes per link")
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache")
    args = ap.parse_args()
    scale = math.sqrt(EI / (RHO_A * L ** 4))
    print(f"exact pinned-free link [rad/s]: {', '.join(f'{b * b * scale:.1f}' for b in PINNED_FREE)}")
    print(f"{'N':>3s} {'case':18s} {'omega_max':>10s} {'lowest nonzero [rad/s]':>24s} {'RK4 h_max [ms]':>15s}")
    for n in args.n:
        for case in args.cases:
            ends, modes = case.split(":")
            w = frequencies(n, ends, int(modes), args.cache)
            pos = np.unique(np.round(w[w > 1e-6], 1))
            print(f"{n:3d} {case:18s} {w[0]:10.1f} {', '.join(f'{v:.1f}' for v in pos[:2]):>24s} "
                  f"{2.83 / w[0] * 1e3:15.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
