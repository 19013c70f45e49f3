"""Deriving an N-link planar pendulum: sympy.physics.mechanics' KanesMethod vs symflex, side by side.

For each N: the wall time of KanesMethod.kanes_equations (derivation only) and
the operation count of its mass matrix and forcing; for symflex, the wall
time to derive, lower, generate and compile the same chain (fresh build
cache), the derivation share, and the instruction count of the generated
mass and force functions. Ratios are KanesMethod time / symflex time.

    python benchmarks/bench_kane_chain.py [--n 1 2 4 6 8] [--flexible] [--timeout 120] [--full]

Rigid (default): N uniform rigid links (KanesMethod: one RigidBody per link).

--flexible: every link is a clamped-free Euler-Bernoulli beam with 3 bending
modes, the next joint at its deformed tip (position and slope). symflex: the
beam source with ``modes: 3``. KanesMethod: the same assumed modes through
``--particles`` point masses per link (link frame rotated by the joint angle;
particle k at x_k A.x + sum_j phi_j(x_k) eta_j A.y; the next link's frame
rotated by the tip slope sum_j phi_j'(L) eta_j), the mode shapes as numbers,
the elastic forces -K eta added to the forcing after ``kanes_equations``
(a diagonal term; its time is not counted).

Each measurement runs in a child process with a time limit (--timeout,
seconds); one that runs out prints '> T'. Once a tool has run out of time for
some N it is not run for larger N (printed '> T*'). --full: N = 1 ... 14.
Defaults: rigid N = 1 2 4 6 8; flexible N = 1 2 3.
"""

import argparse
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import sympy as sp
import sympy.physics.mechanics as me

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symflex.pipeline import build, prepare  # noqa: E402
from symflex.scene import parse_scene  # noqa: E402

N_MODES = 3
BEAM = dict(length=1.0, E=7.0e10, rho=2700.0, A=1.0e-4, I=2.0e-9)   # the symflex chain's beam
BETA_L = (1.8751040687119611, 4.6940911329741745, 7.8547574382376126)   # clamped-free roots


def _ops(km):
    return int(sum(sp.count_ops(e) for e in km.mass_matrix) + sum(sp.count_ops(e) for e in km.forcing))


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
    return dt, _ops(km)


def cantilever_modes(x, L):
    """Clamped-free Euler-Bernoulli modes phi_j(x) (tip value 2) and their slopes, j = 1..3."""
    phi, dphi = [], []
    for bl in BETA_L:
        b = bl / L
        s = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
        phi.append(np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x)))
        dphi.append(b * (np.sinh(b * x) + np.sin(b * x) - s * (np.cosh(b * x) - np.cos(b * x))))
    return np.array(phi), np.array(dphi)


def kane_flexible(n, particles=4):
    """KanesMethod on n flexible links, 3 assumed modes each, ``particles`` point masses per link."""
    L, E, rho, A_, I_ = (BEAM[k] for k in ("length", "E", "rho", "A", "I"))
    xs = (np.arange(particles) + 0.5) * L / particles
    phi, _ = cantilever_modes(xs, L)
    phi_L, dphi_L = cantilever_modes(np.array([L]), L)
    modal_mass = rho * A_ * L / particles * (phi**2).sum(axis=1)
    K = [modal_mass[j] * (BETA_L[j]**2 * np.sqrt(E * I_ / (rho * A_ * L**4)))**2 for j in range(N_MODES)]
    g = sp.Symbol("g")
    mp_ = sp.Float(rho * A_ * L / particles)
    nq = n * (1 + N_MODES)
    q, u = me.dynamicsymbols(f"q1:{nq+1}"), me.dynamicsymbols(f"u1:{nq+1}")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    parent, joint, bodies, loads, elastic = N, O, [], [], []
    for i in range(n):
        th, eta, uth = q[4 * i], q[4 * i + 1:4 * i + 4], u[4 * i]
        A = me.ReferenceFrame(f"A{i}")
        A.orient_axis(parent, parent.z, th)
        A.set_ang_vel(parent, uth * parent.z)
        for k in range(particles):
            w = sum(sp.Float(phi[j, k]) * eta[j] for j in range(N_MODES))
            P = joint.locatenew(f"P{i}_{k}", sp.Float(xs[k]) * A.x + w * A.y)
            P.set_vel(N, joint.vel(N) + P.pos_from(joint).dt(N))
            bodies.append(me.Particle(f"m{i}_{k}", P, mp_))
            loads.append((P, -mp_ * g * N.y))
        w_tip = sum(sp.Float(phi_L[j, 0]) * eta[j] for j in range(N_MODES))
        slope = sum(sp.Float(dphi_L[j, 0]) * eta[j] for j in range(N_MODES))
        nxt = joint.locatenew(f"J{i}", L * A.x + w_tip * A.y)
        nxt.set_vel(N, joint.vel(N) + nxt.pos_from(joint).dt(N))
        T = me.ReferenceFrame(f"T{i}")              # the tip frame: the next joint's parent frame
        T.orient_axis(A, A.z, slope)
        elastic += [0] + [-sp.Float(K[j]) * eta[j] for j in range(N_MODES)]
        parent, joint = T, nxt
    tic = time.perf_counter()
    km = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=[qi.diff() - ui for qi, ui in zip(q, u)])
    km.kanes_equations(bodies, loads)
    dt = time.perf_counter() - tic
    forcing = km.forcing + sp.Matrix(elastic)   # the elastic forces, not timed
    return dt, int(sum(sp.count_ops(e) for e in km.mass_matrix) + sum(sp.count_ops(e) for e in forcing))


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


def _child(fn, args, queue):
    try:
        queue.put(("ok", fn(*args)))
    except Exception as e:  # reported in the table's place, the run goes on
        queue.put(("error", f"{type(e).__name__}: {str(e).splitlines()[0][:120]}"))


def limited(fn, args, timeout):
    """fn(*args) in a child process; ('ok', result), ('error', message) or ('timeout', None)."""
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    p = ctx.Process(target=_child, args=(fn, args, queue))
    p.start()
    p.join(timeout)
    if p.is_alive():
        p.terminate()
        p.join()
        return "timeout", None
    return queue.get() if not queue.empty() else ("error", f"exit code {p.exitcode}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=None)
    ap.add_argument("--flexible", action="store_true", help="3 bending modes per link, in both")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per measurement")
    ap.add_argument("--particles", type=int, default=4, help="KanesMethod point masses per flexible link")
    ap.add_argument("--full", action="store_true", help="N = 1 ... 14")
    args = ap.parse_args()
    ns = args.n or (list(range(1, 15)) if args.full else [1, 2, 3] if args.flexible else [1, 2, 4, 6, 8])
    if args.flexible:
        print(f"N-link planar chain, flexible: 3 clamped-free modes per link; KanesMethod: assumed modes through "
              f"{args.particles} particles per link, kanes_equations only; symflex: beam links, "
              f"derive+generate+compile; limit {args.timeout:g} s per measurement")
        kfun, kargs = kane_flexible, (args.particles,)
    else:
        print(f"N-link planar chain, rigid; KanesMethod: kanes_equations only; symflex: derive+generate+compile; "
              f"limit {args.timeout:g} s per measurement")
        kfun, kargs = kane, ()
    print(f"{'N':>3s} {'Kane [s]':>9s} {'Kane ops':>9s} {'symflex [s]':>12s} {'derive [s]':>11s} "
          f"{'instr M+f':>10s} {'C [kB]':>8s} {'ratio':>7s}")
    lim = f"> {args.timeout:g}"
    k_out = s_out = False
    notes = []
    for n in ns:
        if k_out:
            kst, kres = "skipped", None
        else:
            kst, kres = limited(kfun, (n, *kargs), args.timeout)
        if s_out:
            sst, sres = "skipped", None
        else:
            sst, sres = limited(symflex_build, (n, args.flexible), args.timeout)
        k_out |= kst == "timeout"
        s_out |= sst == "timeout"
        cells = []
        for st, res in ((kst, kres), (sst, sres)):
            if st == "ok":
                cells.append(res)
            else:
                if st == "error":
                    notes.append(f"N = {n}: {res}")
                cells.append(None)
        kt = (f"{cells[0][0]:9.2f}", f"{cells[0][1]:9d}") if cells[0] else \
            ((f"{lim}" if kst == "timeout" else f"{lim}*" if kst == "skipped" else "error").rjust(9), "-".rjust(9))
        if cells[1]:
            st_, sd, ins, cb = cells[1]
            sf = (f"{st_:12.2f}", f"{sd:11.2f}", f"{ins:10d}", f"{cb / 1024:8.0f}")
        else:
            sf = ((f"{lim}" if sst == "timeout" else f"{lim}*" if sst == "skipped" else "error").rjust(12),
                  "-".rjust(11), "-".rjust(10), "-".rjust(8))
        if cells[0] and cells[1]:
            ratio = f"{cells[0][0] / cells[1][0]:6.2f}x"
        elif cells[1] and kst in ("timeout", "skipped"):
            ratio = f"> {args.timeout / cells[1][0]:.1f}x"
        elif cells[0] and sst in ("timeout", "skipped"):
            ratio = f"< {cells[0][0] / args.timeout:.2f}x"
        else:
            ratio = "-"
        print(f"{n:3d} {kt[0]} {kt[1]} {' '.join(sf)} {ratio:>7s}", flush=True)
    if k_out or s_out:
        print(f"'{lim}': ran out of the time limit; '{lim}*': not run, it ran out for a smaller N")
    for note in notes:
        print("error:", note)


if __name__ == "__main__":
    main()
