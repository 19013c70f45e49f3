"""Deriving an N-link planar pendulum: sympy.physics.mechanics' KanesMethod vs symflex, side by side.

For each N: the wall time of KanesMethod.kanes_equations (derivation only) and
the operation count of its mass matrix and forcing; for symflex, the wall
time to derive, lower, generate and compile the same chain (fresh build
cache), the derivation share, and the instruction count of the generated
mass and force functions. Ratios are KanesMethod time / symflex time.

    python benchmarks/bench_kane_chain.py [--n 1 2 4 6 8] [--flexible]

--flexible gives every symflex link 3 clamped bending modes (KanesMethod has
no flexible counterpart; its rigid time is printed for scale).
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import sympy as sp
import sympy.physics.mechanics as me

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symflex.pipeline import build, prepare  # noqa: E402
from symflex.scene import parse_scene  # noqa: E402


def kane(n):
    q, u = me.dynamicsymbols(f"q1:{n+1}"), me.dynamicsymbols(f"u1:{n+1}")
    m, L, g = sp.symbols("m L g")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    frames, bodies, loads, joint = [N], [], [], O
    for i in range(n):
        A = me.ReferenceFrame(f"A{i}")
        A.orient_axis(frames[-1], frames[-1].z, q[i])
        A.set_ang_vel(frames[-1], u[i] * frames[-1].z)
        cm = joint.locatenew(f"C{i}", L / 2 * A.x)
        cm.v2pt_theory(joint, N, A)
        bodies.append(me.RigidBody(f"B{i}", cm, A, m, (me.inertia(A, 0, 0, m * L**2 / 12), cm)))
        loads.append((cm, -m * g * N.y))
        nxt = joint.locatenew(f"J{i}", L * A.x)
        nxt.v2pt_theory(joint, N, A)
        joint = nxt
        frames.append(A)
    tic = time.perf_counter()
    km = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=[qi.diff() - ui for qi, ui in zip(q, u)])
    km.kanes_equations(bodies, loads)
    dt = time.perf_counter() - tic
    ops = int(sum(sp.count_ops(e) for e in km.mass_matrix) + sum(sp.count_ops(e) for e in km.forcing))
    return dt, ops


def chain_text(n, flexible):
    lines = [f"name: chain{n}", "planar: true", "gravity: [0, -9.81, 0]", "bodies:"]
    for i in range(n):
        parent, at = ("ground", "[0, 0, 0]") if i == 0 else (f"l{i}", "tip" if flexible else "end")
        src = ("beam: {length: 1.0, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 2.0e-9, ends: clamped-free, "
               "planes: [y], modes: 3}") if flexible else \
            "rigid: {mass: 1.0, com: [0.5, 0, 0], inertia: [0, 0, 0.083333], points: {end: [1, 0, 0]}}"
        lines += [f"  - name: l{i+1}", f"    {src}",
                  f"    joint: {{type: revolute, parent: {parent}, at: {at}, axis: [0, 0, 1]}}"]
    lines += ["outputs:", "  energy: {kind: energy}", "simulation: {t_end: 1.0}"]
    return "\n".join(lines) + "\n"


def symflex_build(n, flexible):
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        prep = prepare(parse_scene(chain_text(n, flexible), "."))
        b = build(prep, Path(tmp))
        total = time.perf_counter() - tic
        ins = {f["key"]: f["instructions"] for f in b.manifest["functions"]}
        return total, b.timings.get("derive_s", 0.0), ins["mass"] + ins["force"], b.manifest["c_bytes"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[1, 2, 4, 6, 8])
    ap.add_argument("--flexible", action="store_true")
    args = ap.parse_args()
    kind = "flexible (3 modes/link)" if args.flexible else "rigid"
    print(f"N-link planar chain; KanesMethod: rigid, derivation only; symflex: {kind}, derive+generate+compile")
    print(f"{'N':>3s} {'Kane [s]':>9s} {'Kane ops':>9s} {'symflex [s]':>12s} {'derive [s]':>11s} "
          f"{'instr M+f':>10s} {'C [kB]':>8s} {'ratio':>7s}")
    for n in args.n:
        kt, kops = kane(n)
        st, sd, ins, cb = symflex_build(n, args.flexible)
        print(f"{n:3d} {kt:9.2f} {kops:9d} {st:12.2f} {sd:11.2f} {ins:10d} {cb / 1024:8.0f} {kt / st:6.2f}x")


if __name__ == "__main__":
    main()
