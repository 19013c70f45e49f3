"""Flexible N-link chain falling under gravity: symflex against Exudyn's ANCF cable, side by side.

    python benchmarks/bench_chain_exudyn.py                      # N = 4 and 14, 5 repeats
    python benchmarks/bench_chain_exudyn.py --n 14 --no-idas --elements 1 2 --steps 1000 2000 --plot chain.png
    python benchmarks/bench_chain_exudyn.py --n 14 --no-idas --idas-c --modes 2 --pinned-modes 1 --rk-steps 4 12 \
        --elements 1 --steps 1000 --repeats 3

The case: N aluminium links (L = 0.5 m, E = 7e10 Pa, rho = 2700 kg/m^3, A = 1e-4 m^2, I = 1e-9 m^4) on
revolute joints (link 1 at the origin, link i+1 at link i's tip), every joint angle 0.1 rad relative to
its parent, at rest, falling under g = (0, -9.81, 0) for 1 s. Measured: the last tip (x, y), 201 points.

* symflex: bench_chain_build.chain_text(n, "auto") with --modes clamped-free modes per link (2 and 3) and
  --pinned-modes pinned-free modes per link (1 and 2: the same links, their deformation expanded in the
  link's own modes on its pin, which with the joint rotation are the exact modes of a pinned link), each
  built once; time = the integrator call (stats["wall_time_s"]), and the whole simulate_scene call. RK4 at
  the first stable --rk-steps (steps per output), IDAS at rtol 1e-6 (3 modes). Reference: --ref-modes (4)
  modes per link, RK4 at 100 steps per output, so a row's error holds its time-step error and its
  mode-truncation error; the reference's own error is estimated from halved steps and one mode fewer.
  With --idas-c, the pinned-mode chains also run through the generated C IDAS driver (integrator
  idas_c, rtol 1e-6; a second build with the symbolic Jacobian it needs).
* Exudyn: an ObjectANCFCable2D cable per link (--elements per link), RevoluteJoint2D pins on
  MarkerNodePosition (ground - link 1, tip - root: the root slope is free, i.e. the joint's rotation),
  gravity as LoadMassProportional; generalized-alpha, --steps fixed steps, Newton absolute tolerance 1e-6
  (as bench_exudyn.py), EigenSparse unless --dense. Time = SolveDynamic; whole call = model creation +
  Assemble + SolveDynamic. Reference: --ref-elements (4) per link and 4x the steps.

Tip error = |tip - reference| of the same tool at t = 1 s and (max) over the grid; the references' own
errors are estimated from halved steps (and elements). Ratio = the first Exudyn configuration's time over
the row's. Without Exudyn only the symflex side runs. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import multiprocessing as mp
import os
import re
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

L, E, RHO, AREA, INERTIA, G = 0.5, 7.0e10, 2700.0, 1.0e-4, 1.0e-9, 9.81
T_END, N_OUT, Q0 = 1.0, 201, 0.1
TARGET_N, TARGET_ERR, TARGET_RATIO = 14, 3e-5, 10.0


def say(msg):
    print(msg, file=sys.stderr, flush=True)


def row(tool, cfg, run):
    """A table row (tool, configuration, time, whole call, tip); ``run`` a result or a failure string."""
    if isinstance(run, str):
        say(f"  {tool} {cfg}: {run}")
        return tool, f"{cfg}: {run}", math.nan, math.nan, np.full((N_OUT, 2), np.nan)
    return (tool, cfg, *run)


def tip_errors(tip, ref):
    """(error at t_end, max over the grid) of |tip - ref|; tip rows may be NaN where not on the grid."""
    e = np.hypot(tip[:, 0] - ref[:, 0], tip[:, 1] - ref[:, 1])
    return float(e[-1]), float(np.nanmax(e)) if np.isfinite(e).any() else float("nan")


# ----------------------------------------------------------------------------- symflex
def scene_text(n: int, jacobian: str = "auto", modes: int = 3, ends: str = "clamped-free") -> str:
    from bench_chain_build import chain_text
    text = re.sub(r"t_end: [^,]+, n_output: \d+", f"t_end: {T_END}, n_output: {N_OUT}", chain_text(n, "auto"))
    text = text.replace("modes: 3", f"modes: {modes}").replace("clamped-free", ends)
    tips = "".join(f"  tip_{c}: {{kind: position, body: l{n}, point: tip, component: {c}}}\n" for c in "xy")
    text = text.replace("outputs:\n", "outputs:\n" + tips)
    return text if jacobian == "auto" else text.replace("{assembly: auto}", f"{{assembly: auto, jacobian: {jacobian}}}")


STEPS = []   # the integrator's step count of each symflex_run (last run)


def symflex_run(prep, b, opt, repeats):
    """(median integrator time, median whole-call time, tip (n_out, 2)) of simulate_scene."""
    from symflex.run import simulate_scene
    ti, tc = [], []
    for _ in range(repeats):
        tic = time.perf_counter()
        r = simulate_scene(prep, b, opt)
        ti, tc = ti + [r.stats["wall_time_s"]], tc + [time.perf_counter() - tic]
    STEPS.append(int(r.stats.get("nsteps", 0)))
    return statistics.median(ti), statistics.median(tc), np.column_stack([r.output("tip_x"), r.output("tip_y")])


def symflex_limited(prep, b, opt, repeats, limit):
    """symflex_run in a forked child, each run at most ``limit`` s: (ti, tc, tip) or a status string."""
    def work(conn):
        try:
            for _ in range(repeats):
                conn.send((*symflex_run(prep, b, opt, 1), STEPS[-1]))
        except Exception as e:   # SimulationError, or anything else: reported by the parent
            conn.send(f"{type(e).__name__}: {e}")

    parent, child = mp.Pipe(duplex=False)
    proc = mp.get_context("fork").Process(target=work, args=(child,), daemon=True)     # fork: no pickling
    proc.start()
    child.close()
    runs = []
    try:
        while len(runs) < repeats:
            if not parent.poll(limit):
                return f"over the {limit:g} s limit"
            got = parent.recv()       # EOFError: the child died without a word
            if isinstance(got, str):
                return got
            runs.append(got)
    except EOFError:
        return "the child process died"
    finally:
        proc.kill()
        proc.join()
    STEPS.append(runs[-1][3])
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs), runs[-1][2]


def symflex_build(n, modes, args, cache, ends="clamped-free"):
    from symflex.pipeline import build, prepare
    from symflex.scene import parse_scene
    tic = time.perf_counter()
    prep = prepare(parse_scene(scene_text(n, args.jacobian, modes, ends), "."))
    b = build(prep, cache)
    say(f"  symflex N={n}, {modes} {ends} modes/link: built in {time.perf_counter() - tic:.1f} s ({b.manifest.jacobians} "
        f"Jacobians, {b.manifest.c_bytes / 1e6:.1f} MB of C at {b.manifest.opt_level_used})")
    return prep, b


def symflex_side(n, args, cache):
    """Rows (tool, configuration, ti, tc, tip) with the reference first, and the reference's own error."""
    from symflex.simulate import Options, SimulationError
    prep, b = symflex_build(n, args.ref_modes, args, cache)
    ref = symflex_run(prep, b, Options("rk", rk_steps=100), args.repeats)
    half = symflex_run(prep, b, Options("rk", rk_steps=50), 1)[2]
    fewer = symflex_run(*symflex_build(n, args.ref_modes - 1, args, cache), Options("rk", rk_steps=100), 1)[2]
    rows = [("symflex", f"reference: {args.ref_modes} clamped modes/link, rk4, 100 steps/output", *ref)]
    for ends, modes in [("clamped-free", m) for m in args.modes] + [("pinned-free", m) for m in args.pinned_modes]:
        prep, b = symflex_build(n, modes, args, cache, ends)
        short = ends.split("-")[0]
        for k in args.rk_steps:
            try:
                run = symflex_run(prep, b, Options("rk", rk_steps=k), args.repeats)
            except SimulationError:
                say(f"  symflex {modes} {short} modes, rk4 {k} steps/output: unstable")
                continue
            if tip_errors(run[2], ref[2])[1] < 1e-2:     # a bounded but wrong run would count as unstable too
                rows.append(("symflex", f"{modes} {short} modes/link, rk4, {k} steps/output", *run))
                break
            say(f"  symflex {modes} {short} modes, rk4 {k} steps/output: bounded but wrong (treated as unstable)")
        if not args.no_idas and (modes == 3 or ends == "pinned-free"):
            say(f"  symflex N={n}: idas rtol 1e-6 (limit {args.idas_limit:g} s per run)")
            run = symflex_limited(prep, b, Options("idas", 1e-6, 1e-8), args.repeats, args.idas_limit)
            steps = f", {STEPS[-1]} steps" if not isinstance(run, str) else ""
            rows.append(row("symflex", f"{modes} {short} modes/link, idas 1e-6{steps}", run))
        if args.idas_c and ends == "pinned-free":      # the generated C driver: needs the analytic Jacobian
            from symflex.pipeline import build, prepare
            from symflex.scene import parse_scene
            say(f"  symflex N={n}: idas_c rtol 1e-6 (the C driver; a build with the symbolic Jacobian)")
            prep_c = prepare(parse_scene(scene_text(n, "symbolic", modes, ends), "."))
            b_c = build(prep_c, cache)
            symflex_run(prep_c, b_c, Options("idas_c", 1e-6, 1e-8), 1)     # builds the driver beside the library
            run = symflex_run(prep_c, b_c, Options("idas_c", 1e-6, 1e-8), args.repeats)
            rows.append(("symflex", f"{modes} {short} modes/link, idas_c 1e-6, {STEPS[-1]} steps", *run))
    # the reference's own error: its time-step error (RK4: (half - ref) / 15) plus at most its truncation
    # error, bounded by the change from one mode fewer (the modal series converges monotonically here)
    return rows, tip_errors(half, ref[2])[0] / 15.0 + tip_errors(fewer, ref[2])[0]


# ----------------------------------------------------------------------------- Exudyn
def exudyn_chain(exu, n, n_el):
    """The chain of ANCF cables pinned together: (SC, mbs, tip sensor), assembled."""
    from exudyn.itemInterface import (LoadMassProportional, MarkerBodyMass, MarkerBodyPosition, MarkerNodePosition,
                                      NodePoint2DSlope1, ObjectANCFCable2D, ObjectGround, RevoluteJoint2D, SensorNode)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ObjectGround(referencePosition=[0, 0, 0]))
    prev = mbs.AddMarker(MarkerBodyPosition(bodyNumber=ground, localPosition=[0, 0, 0]))
    root = np.zeros(2)
    for k in range(1, n + 1):
        d = np.array([math.cos(Q0 * k), math.sin(Q0 * k)])      # link k's absolute angle: 0.1 k
        nodes = [mbs.AddNode(NodePoint2DSlope1(referenceCoordinates=[*(root + d * L * j / n_el), *d]))
                 for j in range(n_el + 1)]
        for a, b in zip(nodes, nodes[1:]):
            cable = mbs.AddObject(ObjectANCFCable2D(length=L / n_el, massPerLength=RHO * AREA, nodeNumbers=[a, b],
                                                    bendingStiffness=E * INERTIA, axialStiffness=E * AREA))
            mass = mbs.AddMarker(MarkerBodyMass(bodyNumber=cable))
            mbs.AddLoad(LoadMassProportional(markerNumber=mass, loadVector=[0, -G, 0]))
        first = mbs.AddMarker(MarkerNodePosition(nodeNumber=nodes[0]))
        mbs.AddObject(RevoluteJoint2D(markerNumbers=[prev, first]))     # a pin: the root slope is free
        prev = mbs.AddMarker(MarkerNodePosition(nodeNumber=nodes[-1]))
        root = root + d * L
    sensor = mbs.AddSensor(SensorNode(nodeNumber=nodes[-1], storeInternal=True, writeToFile=False,
                                      outputVariableType=exu.OutputVariableType.Position))
    mbs.Assemble()
    return SC, mbs, sensor


def _settings(exu, steps, args):
    ss = exu.SimulationSettings()
    ti = ss.timeIntegration
    ti.numberOfSteps, ti.endTime, ti.verboseMode = steps, T_END, 0
    ti.newton.absoluteTolerance = 1e-6     # as bench_exudyn.py: tighter stalls on the axial stiffness' round-off
    ti.generalizedAlpha.spectralRadius = args.spectral_radius
    ss.solutionSettings.writeSolutionToFile = False
    ss.solutionSettings.sensorsWritePeriod = T_END / (N_OUT - 1)
    ss.linearSolverType = exu.LinearSolverType.EXUdense if args.dense else exu.LinearSolverType.EigenSparse
    return ss


def exudyn_run(exu, n, n_el, steps, args, repeats):
    """(median SolveDynamic time, median whole call, tip (n_out, 2), NaN off the grid) or a status string."""
    ts, tc = [], []
    for _ in range(repeats):
        tic = time.perf_counter()
        SC, mbs, sensor = exudyn_chain(exu, n, n_el)
        t0 = time.perf_counter()
        try:
            mbs.SolveDynamic(_settings(exu, steps, args))
        except Exception as e:   # Exudyn's SolverError (or RuntimeError) when Newton gives up
            return f"failed: {type(e).__name__}"
        ts, tc = ts + [time.perf_counter() - t0], tc + [time.perf_counter() - tic]
    d, tip = np.asarray(mbs.GetSensorStoredData(sensor)), np.full((N_OUT, 2), np.nan)
    rows, cols = np.nonzero(np.abs(d[:, 0, None] - np.linspace(0.0, T_END, N_OUT)) < 1e-9)   # rows on the grid
    tip[cols] = d[rows, 1:3]
    tip[-1] = d[-1, 1:3]                                             # the final state, always
    return statistics.median(ts), statistics.median(tc), tip


def exudyn_side(exu, n, args):
    """Rows like symflex_side's (the reference first) and the reference's own error estimate."""
    ne_ref, st_ref = args.ref_elements, 4 * max(args.steps)
    say(f"  Exudyn N={n}: reference {ne_ref} el./link, {st_ref} steps, and with half of each")
    ref, h_steps, h_els = (exudyn_run(exu, n, ne, st, args, r) for ne, st, r in
                           ((ne_ref, st_ref, args.repeats), (ne_ref, st_ref // 2, 1), (ne_ref // 2, st_ref, 1)))
    if any(isinstance(r, str) for r in (ref, h_steps, h_els)):
        raise SystemExit(f"Exudyn reference runs: {ref if isinstance(ref, str) else 'a check failed'}")
    e_steps = tip_errors(h_steps[2], ref[2])[0] / 3.0     # second order in time
    e_els = tip_errors(h_els[2], ref[2])[0]               # the whole difference
    rows = [("Exudyn", f"reference: {ne_ref} el./link, {st_ref} steps", *ref)]
    for ne in args.elements:
        for st in args.steps:
            say(f"  Exudyn N={n}: {ne} el./link, {st} steps")
            run = exudyn_run(exu, n, ne, st, args, args.repeats)
            rows.append(row("Exudyn", f"{ne} el./link, {st} steps", run))
    return rows, max(e_steps, e_els)


# ----------------------------------------------------------------------------- report
def table(n, sym, exu_rows, notes):
    base = exu_rows[1][2] if exu_rows else math.nan
    print(f"\nN = {n} links, tip of l{n} at t = 1 s; times: medians")
    print(f"{'tool':8s} {'configuration':50s} {'integr. [s]':>11s} {'call [s]':>9s} {'err t=1 [m]':>11s} "
          f"{'max err [m]':>11s} {'Exudyn/this':>11s}")
    out = []
    for rows in (sym, exu_rows):
        for tool, cfg, ti, tc, tip in rows:
            e1, emax = tip_errors(tip, rows[0][4])
            out.append((tool, cfg, ti, e1))
            ratio = f"{base / ti:10.1f}x" if math.isfinite(base) and ti > 0 else f"{'-':>11s}"
            print(f"{tool:8s} {cfg:50s} {ti:11.4f} {tc:9.4f} {e1:11.2e} {emax:11.2e} {ratio}")
    print("\n".join(notes))
    return out


def target_line(runs):
    def cheapest(tool):
        ok = [r for r in runs if r[0] == tool and not r[1].startswith("reference") and r[3] <= TARGET_ERR]
        return min(ok, key=lambda r: r[2]) if ok else None
    s, x = cheapest("symflex"), cheapest("Exudyn")
    head = f"target: {TARGET_N} links, {TARGET_RATIO:g}x Exudyn at equal tip accuracy ({TARGET_ERR:g} m): "
    if not (s and x):
        print(head + f"not decided (no {'symflex' if not s else 'Exudyn'} run within {TARGET_ERR:g} m)")
        return
    ratio = x[2] / s[2]
    print(head + f"symflex {s[1]} {s[2]:.4f} s vs Exudyn {x[1]} {x[2]:.4f} s = {ratio:.1f}x: "
          f"{'met' if ratio >= TARGET_RATIO else 'not met'} (cheapest runs within {TARGET_ERR:g} m of their own "
          f"tool's reference, among the configurations in the table)")
    print(f"real time: {T_END / s[2]:.1f} (symflex), {T_END / x[2]:.2f} (Exudyn)")


def plot(path, results):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.linspace(0.0, T_END, N_OUT)
    fig, axes = plt.subplots(2, len(results), figsize=(5 * len(results), 6), squeeze=False, sharex=True)
    for j, (n, sym_tip, exu_tip) in enumerate(results):
        axes[0, j].plot(t, sym_tip[:, 1], label="symflex (reference)")
        if exu_tip is not None:
            axes[0, j].plot(t, exu_tip[:, 1], "--", label="Exudyn ANCF (reference)")
            axes[1, j].plot(t, exu_tip[:, 1] - sym_tip[:, 1])
        axes[0, j].set(title=f"N = {n}: tip of the last link", ylabel="y [m]")
        axes[1, j].set(xlabel="t [s]", ylabel="y Exudyn - y symflex [m]")
        axes[0, j].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def compare(n, args, exu, cache):
    """Both tools at N links: print the table (and at N = 14 the target); (n, symflex ref tip, Exudyn ref tip)."""
    sym, sym_ref_err = symflex_side(n, args, cache)
    notes = [f"symflex reference's own error (|RK4(100) - RK4(50)|/15 + |{args.ref_modes} - {args.ref_modes - 1} "
             f"modes|): {sym_ref_err:.1e} m"]
    exu_rows = []
    if exu is not None:
        exu_rows, exu_ref_err = exudyn_side(exu, n, args)
        d1, dmax = tip_errors(exu_rows[0][4], sym[0][4])
        notes += [f"Exudyn reference's own error (half steps /3, half elements): {exu_ref_err:.1e} m",
                  f"references: symflex - Exudyn tip at t = 1 s {d1:.2e} m, max over the grid {dmax:.2e} m (the issue: "
                  f"~1.8e-5 m at N = 14, ~1.1e-4 m at N = 4: symflex keeps the section's rotary inertia, Cable2D "
                  f"does not; symflex's links are axially rigid, Cable2D's extensible: EA = {E * AREA:g} N)",
                  f"Exudyn {exu.__version__}, {'exudynCPPfast' if 'exudyn.exudynCPPfast' in sys.modules else 'exudynCPP'}, "
                  f"{'dense' if args.dense else 'EigenSparse'}, rho_inf {args.spectral_radius:g}; "
                  f"ratio base: Exudyn {exu_rows[1][1]}"]
    runs = table(n, sym, exu_rows, notes)
    if n == TARGET_N and exu is not None:
        target_line(runs)
    return n, sym[0][4], (exu_rows[0][4] if exu_rows else None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[4, 14], help="numbers of links")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--modes", type=int, nargs="+", default=[2, 3], help="symflex modes per link")
    ap.add_argument("--pinned-modes", type=int, nargs="*", default=[1, 2],
                    help="symflex pinned-free modes per link (the link's own modes on its pin)")
    ap.add_argument("--ref-modes", type=int, default=4, help="symflex reference's clamped modes per link")
    ap.add_argument("--rk-steps", type=int, nargs="+", default=[4, 6, 8, 10, 11, 12, 14, 16, 20, 25, 30, 40, 50],
                    help="RK4 steps per output tried in order; the first stable one is timed")
    ap.add_argument("--jacobian", default="auto", choices=("auto", "symbolic", "finite_difference"),
                    help="symflex build.jacobian (auto: the scene's; symbolic ones make big C, compiled at -O0)")
    ap.add_argument("--no-idas", action="store_true")
    ap.add_argument("--idas-limit", type=float, default=120.0, help="seconds per IDAS run")
    ap.add_argument("--idas-c", action="store_true",
                    help="also the generated C IDAS driver (integrator idas_c) on the pinned-mode chains")
    ap.add_argument("--elements", type=int, nargs="+", default=[2], help="Exudyn elements per link")
    ap.add_argument("--steps", type=int, nargs="+", default=[2000], help="Exudyn steps over 1 s")
    ap.add_argument("--ref-elements", type=int, default=4, help="Exudyn reference's elements per link")
    ap.add_argument("--spectral-radius", type=float, default=0.9, help="generalized-alpha rho_inf")
    ap.add_argument("--dense", action="store_true", help="Exudyn's dense linear solver instead of EigenSparse")
    ap.add_argument("--no-fast", action="store_true", help="Exudyn's standard build instead of exudynCPPfast")
    ap.add_argument("--cache", type=Path, default=None, help="symflex build cache (default: a temporary one)")
    ap.add_argument("--plot", type=Path, default=None, help="write the tip y(t) plot (PNG) here")
    args = ap.parse_args()
    os.environ.setdefault("SYMFLEX_QUIET", "1")
    warnings.simplefilter("ignore", DeprecationWarning)
    if not args.no_fast:
        sys.exudynFast = True       # Exudyn's documented switch to its fast module
    try:
        with contextlib.redirect_stdout(sys.stderr):
            import exudyn as exu
    except ImportError:
        exu = None
        print("bench_chain_exudyn: Exudyn is not installed (pip install -e '.[peers]'): symflex side only")
    tmp = tempfile.TemporaryDirectory()
    cache = args.cache or Path(tmp.name)
    results = [compare(n, args, exu, cache) for n in args.n]
    if TARGET_N not in args.n:
        print(f"target: {TARGET_N} links not run (--n {TARGET_N})")
    if args.plot:
        plot(args.plot, results)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
