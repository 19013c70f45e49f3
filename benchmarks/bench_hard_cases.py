"""Hard cases as a table: stiffness and large motion, each against a reference outside symflex.

    python benchmarks/bench_hard_cases.py [--plot docs/img/hard_cases.png]

1. A spinning steel rod (tests/test_hard_cases.py) whose axial modes are 150 to 750 times faster
   than its first bending mode, integrated by IDAS: the tip stretch after the spin-up against the
   closed form of the spinning rod, for 1, 3 and 6 axial modes, with steps and time.
2. The spin-up beam driven to 4, 6 and 8 rad/s (1.4 to 2.7 times its first bending frequency;
   tip deflections 0.53 to 0.93 m on 8 m): the second-order model, and the fourth-order one with
   the modes at 3/4 of the final speed, against the rigid-segment reference (80 segments,
   extrapolated), with RK4 (2 steps per output) times.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from symflex.run import run_scene  # noqa: E402
from symflex.scene import parse_scene  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plot", type=Path, default=None)
    args = ap.parse_args()
    import spinup_reference as sr
    import test_hard_cases as hc

    print("1. spinning rod, axial modes against bending (first bending 8.4 Hz), IDAS rtol 1e-8")
    exact = hc.spinning_rod_stretch(2.1e11, 7850.0, 1.0, 30.0)
    print(f"{'axial modes':>11s} {'top axial [Hz]':>14s} {'ratio':>6s} {'steps':>7s} {'time [ms]':>9s} "
          f"{'tip stretch [m]':>16s} {'rel. error':>10s}")
    for n in (1, 3, 6):
        r = run_scene(parse_scene(hc.STIFF_AXIAL.format(n=n), ROOT / "examples"), out=None)
        f_top = (n - 0.5) / (2.0 * 1.0) * np.sqrt(2.1e11 / 7850.0)
        u = r.result.output("tip_axial")[-1]
        print(f"{n:11d} {f_top:14.0f} {f_top / 8.35:6.0f} {r.result.stats['nsteps']:7d} "
              f"{r.result.stats['wall_time_s'] * 1e3:9.1f} {u:16.6e} {u / exact - 1:10.1e}")
    print(f"closed form: tan(kL)/k - L = {exact:.6e} m\n")

    print("2. spin-up beam at higher final speeds (first bending frequency 2.91 rad/s)")
    print(f"{'Os [rad/s]':>10s} {'peak [m]':>9s} {'2nd order err [m]':>18s} {'4th order err [m]':>18s} "
          f"{'ratio':>6s} {'rk4 2nd [ms]':>12s} {'rk4 4th [ms]':>12s}")
    rows = []
    for Os in (4.0, 6.0, 8.0):
        t = np.linspace(0.0, 20.0, 401)
        ref = sr.tip_deflection(t, n_segments=80, extrapolate=True, Omega_s=Os)
        res = {}
        for key, ex, spin in (("2", "spin_up_beam", None), ("4", "spin_up_beam_fourth_order", 0.75 * Os)):
            text = (ROOT / "examples" / f"{ex}.yaml").read_text().replace("Os: 4.0", f"Os: {Os}").replace(
                f"name: {ex}", f"name: {ex}_os{int(Os)}").replace("integrator: idas", "integrator: rk\n  rk_steps: 2")
            if spin is not None:
                text = text.replace("spin: [0, 0, 3.0]", f"spin: [0, 0, {spin}]")
            r = run_scene(parse_scene(text, ROOT / "examples"), out=None).result
            res[key] = (float(np.abs(r.output("tip_deflection") - ref).max()), r.stats["wall_time_s"])
        rows.append((Os, res["2"][0], res["4"][0]))
        print(f"{Os:10.1f} {np.abs(ref).max():9.3f} {res['2'][0]:18.2e} {res['4'][0]:18.2e} "
              f"{res['2'][0] / res['4'][0]:6.1f} {res['2'][1] * 1e3:12.2f} {res['4'][1] * 1e3:12.2f}")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(5.5, 3.5))
        ax.semilogy([r[0] for r in rows], [r[1] for r in rows], "o-", label="second order, 4 modes")
        ax.semilogy([r[0] for r in rows], [r[2] for r in rows], "s-", label="fourth order, 4 modes at 3/4 Os")
        ax.set_xlabel("final hub speed Os [rad/s]")
        ax.set_ylabel("max tip error vs. reference [m]")
        ax.set_title("Spin-up beam at higher speeds; python benchmarks/bench_hard_cases.py", fontsize=8)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
