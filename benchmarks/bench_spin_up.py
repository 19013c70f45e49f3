"""Spin-up beam (examples/spin_up_beam.yaml: 4 modes, stiffened, 20 s): time and accuracy per integrator.

Prints, for each integrator and tolerance, the median wall time of the
integration over repeats, the steps, the max tip-deflection error against a
tight IDAS reference (rtol 1e-11), and the ratio against a baseline measured
side by side: scipy's solve_ivp (RK45) driving the same compiled ODE function
from Python, one Python call per right-hand side (what keeping Python in the
loop costs).

The last column accounts for the integrator's own cost: its time divided by
(residual evaluations x one compiled evaluation + Jacobian evaluations x one
compiled Jacobian), each compiled cost measured by a small C program cycling through the reference
trajectory (the residual and the ODE; no Python, no CasADi call) or, for the
Jacobians, by a mapped call of 2000 evaluations. RK4 (the library's C loop
over its compiled step) evaluates the ODE 4 times a step;
CVODES and IDAS report their evaluations (nfevals, n_call_jacF). A ratio near
1 means the time goes into the model, not into the integrator or Python.

    python benchmarks/bench_spin_up.py [--repeats 7] [--scene examples/spin_up_beam_fourth_order.yaml]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from symflex.initial import initial_state  # noqa: E402
from symflex.pipeline import build, parameter_vector, prepare  # noqa: E402
from symflex.prune import c_time_per_evaluation  # noqa: E402
from symflex.run import load_model, simulate_scene  # noqa: E402
from symflex.scene import load_scene  # noqa: E402
from symflex.simulate import Options  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--scene", type=Path, default=ROOT / "examples" / "spin_up_beam.yaml",
                    help="a spin-up scene with a tip_deflection output (default: examples/spin_up_beam.yaml)")
    args = ap.parse_args()
    prep = prepare(load_scene(args.scene))
    b = build(prep, progress=lambda m: print(m, file=sys.stderr))
    ref = simulate_scene(prep, b, Options("idas", 1e-11, 1e-13))
    tip_ref = ref.output("tip_deflection")
    grid = ref.t

    # baseline: Python in the loop (scipy RK45 calling the compiled ODE through CasADi's Python API)
    model = load_model(b)
    p = parameter_vector(prep, model.layout)
    x0 = initial_state(model.layout, prep.scene)
    ode = model.function("ode")
    i_tip = model.layout.y.index("tip_deflection")
    fo = model.function("outputs")

    def compiled_cost(f, args, k=2000):
        fm = f.map(k)
        margs = [ca.DM(np.tile(np.asarray(a, dtype=float).reshape(-1, 1), (1, k))) for a in args]  # converted once
        ts = []
        for _ in range(5):
            tic = time.perf_counter()
            fm(*margs)
            ts.append((time.perf_counter() - tic) / k)
        return statistics.median(ts)

    dae = model.function("dae")
    z0 = model.consistent_z(0.0, x0, p)
    nil = np.zeros(0)
    # ode and dae: a C program cycling through the reference trajectory (prune.c_time_per_evaluation);
    # the Jacobians (not wrapped in the library's C API): a mapped CasADi call, its call overhead included
    Z = np.array([model.consistent_z(t, x, p) for t, x in zip(grid, ref.x)])
    samples = (grid, ref.x, Z)
    cost = {"ode": c_time_per_evaluation(b, samples, p, key="ode") or compiled_cost(ode, [0.0, x0, nil, p, nil]),
            "dae": c_time_per_evaluation(b, samples, p, key="dae") or compiled_cost(dae, [0.0, x0, z0, p, nil]),
            "jac_ode": compiled_cost(ode.jacobian(), [0.0, x0, nil, p, nil] + [np.zeros(ode.numel_out(i)) for i in range(4)]),
            "jac_dae": compiled_cost(dae.jacobian(), [0.0, x0, z0, p, nil] + [np.zeros(dae.numel_out(i)) for i in range(4)])}

    def ideal(meth, stats, steps):
        if meth == "rk":
            return 4 * steps * cost["ode"]
        f, j = ("dae", "jac_dae") if meth == "idas" else ("ode", "jac_ode")
        return stats.get("nfevals", 0) * cost[f] + stats.get("n_call_jacF", 0) * cost[j]

    def rhs(t, x):
        return np.array(ode(t, x, np.zeros(0), p, np.zeros(0))[0]).ravel()

    base_t = []
    for _ in range(max(3, args.repeats // 2)):
        tic = time.perf_counter()
        sol = solve_ivp(rhs, (0, grid[-1]), x0, method="RK45", rtol=1e-6, atol=1e-8, t_eval=grid)
        base_t.append(time.perf_counter() - tic)
    base = statistics.median(base_t)
    tip_base = np.array([float(fo(t, x, p, [])[i_tip]) for t, x in zip(sol.t, sol.y.T)])
    err_base = np.abs(tip_base - tip_ref).max()

    rows = [("scipy RK45 + Python calls (baseline)", "1e-6", sol.nfev, base, err_base, sol.nfev * cost["ode"])]
    cases = [("idas", 1e-4, 1e-6), ("idas", 1e-6, 1e-8), ("cvodes", 1e-4, 1e-6), ("cvodes", 1e-6, 1e-8),
             ("adams", 1e-4, 1e-6), ("adams", 1e-6, 1e-8), ("rk", 2, None), ("rk", 4, None)]
    for meth, a, b_ in cases:
        opt = Options(meth, rk_steps=a) if meth == "rk" else Options(meth, a, b_)
        ts = []
        for _ in range(args.repeats):
            r = simulate_scene(prep, b, opt)
            ts.append(r.stats["wall_time_s"])
        err = np.abs(r.output("tip_deflection") - tip_ref).max()
        label = f"{meth} ({a} steps/output)" if meth == "rk" else f"{meth}"
        steps = r.stats.get("nsteps", a * (len(grid) - 1))
        rows.append((label, "-" if meth == "rk" else f"{a:g}", steps, statistics.median(ts), err,
                     ideal(meth, r.stats, steps)))
    print(f"{prep.scene.name}, 20 s, {len(grid)} outputs; median of {args.repeats} repeats; "
          f"reference: idas rtol 1e-11 ({ref.stats['nsteps']} steps)")
    print("compiled cost per evaluation [us] (ode, dae: in C; jac: a mapped CasADi call): "
          + ", ".join(f"{k} {v * 1e6:.3f}" for k, v in cost.items()))
    print(f"{'integrator':40s} {'rtol':>6s} {'steps/nfev':>10s} {'time [ms]':>10s} {'tip err [m]':>12s} {'speed-up':>9s} "
          f"{'time/(evals x cost)':>20s}")
    for label, rtol, steps, t, err, ide in rows:
        print(f"{label:40s} {rtol:>6s} {steps:>10d} {t * 1e3:10.2f} {err:12.2e} {base / t:9.1f}x {t / ide:19.2f}x")


if __name__ == "__main__":
    main()
