"""The files of ``symflex bench`` (:mod:`symflex.bench`): the CSV tables, the two diagrams and report.md.

Each takes the result dict of :func:`symflex.bench.bench_scene` (or its rows) and writes or returns one file's
content; docs/bench.md says how to read them.
"""

from __future__ import annotations

import csv
import io
import os
import platform
import tempfile
from pathlib import Path

import casadi as ca

from .bench_common import ATOL_FACTOR, CHECK_RTOL, DIVERGED, METHOD_LABELS, N_EVAL
from .simulate import Options

WP_COLUMNS = ["method", "rtol_or_steps", "steps", "time_s", "error"]
MODEL_COLUMNS = ["label", "frame", "modes_setting", "n_modes", "total_ops", "force_instructions", "c_bytes",
                 "derive_s", "lower_s", "generate_s", "compile_s", "eval_force_s", "sim_time_s", "steps", "error",
                 "map_position_residual", "map_velocity_residual", "note"]


# ---------------------------------------------------------------------------
# CSV tables
# ---------------------------------------------------------------------------
def _csv(rows, cols) -> str:
    """``rows`` (dicts) as CSV with the columns ``cols``: None as empty, floats as their repr."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (repr(float(r[c])) if isinstance(r[c], float) else r[c])
                    for c in cols])
    return buf.getvalue()


def work_precision_csv(rows) -> str:
    """work_precision.csv: one row per integrator run (the columns ``WP_COLUMNS``)."""
    return _csv(rows, WP_COLUMNS)


def models_csv(rows) -> str:
    """models.csv: one row per model configuration (``MODEL_COLUMNS``; compile_s "cached" if reused)."""
    return _csv([dict(r, compile_s="cached" if r["reused"] else r["compile_s"]) for r in rows], MODEL_COLUMNS)


# ---------------------------------------------------------------------------
# diagrams
# ---------------------------------------------------------------------------
def _savefig(fig, path: Path) -> None:
    """Write ``fig`` to ``path`` atomically (a temporary file in the same directory, then a rename)."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    fd, tmp = tempfile.mkstemp(dir=Path(path).parent, prefix=f".{Path(path).stem}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)


def plot_work_precision(result: dict, path: Path) -> None:
    """work_precision.png: error against integration time per method, labelled by rtol or RK4 steps."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    floor = 1e-17
    for m, marker in (("idas", "o"), ("cvodes", "s"), ("adams", "^"), ("idas_c", "v"), ("rk", "D")):
        # in the order of the nominal work (tightening rtol, more RK steps), however noisy the times
        rows = sorted((r for r in result["work_precision"] if r["method"] == m),
                      key=lambda r: r["rtol_or_steps"] if m == "rk" else -r["rtol_or_steps"])
        if not rows:
            continue
        ax.loglog([r["time_s"] for r in rows], [max(r["error"], floor) for r in rows], marker=marker, lw=1,
                  label=METHOD_LABELS[m])
        for r in rows:
            txt = f"{r['rtol_or_steps']}" if m == "rk" else f"{r['rtol_or_steps']:.0e}".replace("e-0", "e-")
            ax.annotate(txt, (r["time_s"], max(r["error"], floor)), fontsize=6, alpha=0.7,
                        xytext=(3, 3), textcoords="offset points")
    ax.axhline(result["recommendation"]["target_error"], color="gray", ls="--", lw=0.8, label="target error")
    ax.axhline(max(result["reference"]["error_estimate"], floor), color="k", ls=":", lw=0.8,
               label="reference error (estimate)")
    ax.set_xlabel("integration wall time [s] (median of repeats)")
    ax.set_ylabel(f"max |y - y_ref| / max |y_ref|   ({result['output']})")
    ax.set_title(f"{result['scene']}: work-precision (labels: rtol, or RK4 steps per output interval)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    _savefig(fig, path)


def plot_models(result: dict, path: Path) -> None:
    """models.png: error against simulation time per model configuration (hollow: another system)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    floor = 1e-17
    rows = sorted((r for r in result["models"] if r["error"] is not None), key=lambda r: r["sim_time_s"])
    for k, r in enumerate(rows):
        e = max(r["error"], floor)
        color = "C1" if r["label"].startswith("modes") else "C0"
        ax.loglog([r["sim_time_s"]], [e], "o", color=color, mfc="none" if r["note"] else color)
        dy = (10, -14, 22, -26)[k % 4]   # staggered labels: neighbours in time often have equal errors
        ax.annotate(f"{r['label']} ({r['total_ops']} ops)", (r["sim_time_s"], e), fontsize=7,
                    xytext=(4, dy), textcoords="offset points",
                    arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "gray"})
    o = result["own_options"]
    ax.set_xlabel(f"integration wall time [s] ({o.method}, rtol {o.rtol:g}, atol {o.atol:g})")
    ax.set_ylabel(f"error against the scene's reference ({result['output']})")
    ax.set_title(f"{result['scene']}: model choices (blue: frames, orange: mode counts; "
                 "hollow: not the scene's system, see the notes)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    if rows:
        ax.margins(0.3)
    _savefig(fig, path)


# ---------------------------------------------------------------------------
# report.md
# ---------------------------------------------------------------------------
def _fmt(v, spec=".3g"):
    """``v`` formatted with ``spec``, or "-" for None."""
    return "-" if v is None else format(v, spec)


def _opt_text(o: Options) -> str:
    """Integrator options in words."""
    if o.method == "rk":
        return f"rk (RK4), rk_steps {o.rk_steps} per output interval"
    return f"{o.method}, rtol {o.rtol:g}, atol {o.atol:.3g}"


def report_markdown(r: dict) -> str:
    """The text of report.md for the result ``r`` of :func:`symflex.bench.bench_scene`.

    Parameters
    ----------
    r : dict
        The result (its ``timings_s`` and ``load_average`` included; ``files`` is not read).

    Returns
    -------
    str
        Sections: the header, Recommendation, Definitions, Work-precision, Model choices and, if runs were
        skipped, Skipped.
    """
    return "\n".join(_report_header(r) + _report_recommendation(r["recommendation"]) + _report_definitions(r)
                     + _report_work_precision(r) + _report_models(r) + _report_skipped(r["skipped"]))


def _report_header(r: dict) -> list[str]:
    """The title, the settings, the machine and the load average."""
    st = r["settings"]
    L = [f"# Benchmark: {r['scene']}", ""]
    L += [f"Output `{r['output']}` on {r['n_output']} points over {r['t_end']:g} s. "
          f"{'Quick' if r['quick'] else 'Full'} settings: {st.repeats} repeats, rtol "
          f"{', '.join(f'{x:g}' for x in st.tolerances)}; RK4 steps per output interval "
          f"{', '.join(str(k) for k in st.rk_steps)}. Machine: {platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}, CasADi {ca.__version__}. The benchmark took "
          f"{r['timings_s']['total_s']:.1f} s.", ""]
    la = r["load_average"]
    if None not in la:
        busy = max(la) > 0.5 * (os.cpu_count() or 1)
        L += [f"Load average (1 min) at the start and the end: {la[0]:.2f}, {la[1]:.2f}"
              + (": other processes competed for the CPUs, so the times are noisier than usual (compare the "
                 "steps, which do not depend on the load)." if busy else "."), ""]
    return L


def _report_recommendation(rec: dict) -> list[str]:
    """## Recommendation: the cheapest run meeting the target, or the most accurate one, and its re-run."""
    L = ["## Recommendation", ""]
    if rec.get("method") is None:
        L += ["No integrator run succeeded; no recommendation.", ""]
    elif rec["met"]:
        L += [f"**Recommendation: {_opt_text(rec['options'])}** is the cheapest configuration meeting the target "
              f"error {rec['target_error']:g}: {rec['time_s'] * 1e3:.3g} ms (median), error {rec['error']:.3g}. "
              f"Re-run: error {rec['rerun_error']:.3g} "
              f"({'meets' if rec['rerun_error'] <= rec['target_error'] else 'MISSES'} the target), "
              f"{rec['rerun_time_s'] * 1e3:.3g} ms."
              + (" RK4 has no error control: its error holds for this scene, its duration and its output grid, "
                 "and changes with them." if rec["method"] == "rk" else ""), ""]
    else:
        L += [f"**Recommendation: none meets the target error {rec['target_error']:g}**; the most accurate run is "
              f"{_opt_text(rec['options'])} with error {rec['error']:.3g} ({rec['time_s'] * 1e3:.3g} ms; re-run: "
              f"error {rec['rerun_error']:.3g}).", ""]
    return L


def _report_definitions(r: dict) -> list[str]:
    """## Definitions: the error, divergence, the time, atol and the reference with its error estimate."""
    ref, o = r["reference"], r["own_options"]
    return ["## Definitions", "",
            f"* **error**: max over the output grid of |y − y_ref| divided by max |y_ref| "
            f"(= {ref['max_abs']:.6g}); a relative error of the whole output history.",
            f"* a run whose error exceeds {DIVERGED:g} (off by more than the output's own size) counts as diverged "
            "and is listed under Skipped, as are runs the integrator gave up on.",
            "* **time**: median over the repeats of the wall time of the integrator call "
            "(`stats['wall_time_s']`): no derivation, compilation, integrator set-up or output evaluation.",
            f"* **atol** = rtol × {ATOL_FACTOR:g} × s, with the state scale s = {r['state_scale']:.4g}: the median "
            f"over the states of max_t |x_i(t)| in a run with the scene's own settings ({_opt_text(o)}).",
            f"* **reference**: {ref['method']} at rtol {ref['rtol']:g}, atol {ref['atol']:.3g} ({ref['steps']} "
            f"steps, {ref['time_s'] * 1e3:.3g} ms). Its error is estimated at **{ref['error_estimate']:.3g}**, the "
            f"largest of its relative distances (same metric) to runs at rtol {CHECK_RTOL:g}: "
            + "; ".join(f"{k}: {_fmt(v)}" for k, v in ref["checks"].items()) + ".", ""]


def _report_work_precision(r: dict) -> list[str]:
    """The smallest error against the reference's estimate, and ## Work-precision: the diagram and the table."""
    ref, wp = r["reference"], r["work_precision"]
    L = []
    smallest = min((x["error"] for x in wp), default=None)
    if smallest is not None:
        L += [f"The smallest error reported below is {smallest:.3g}, "
              f"{'above' if smallest > ref['error_estimate'] else 'NOT above'} the reference's error estimate"
              f"{'' if smallest > ref['error_estimate'] else ' (errors near the estimate are not resolved)'}.", ""]
    L += ["## Work-precision", "", "![work-precision](work_precision.png)", "",
          "| method | rtol (RK4: steps/output) | atol | steps | time [ms] | error |",
          "|---|---|---|---|---|---|"]
    for x in wp:
        tol = str(x["rtol_or_steps"]) if x["method"] == "rk" else f"{x['rtol_or_steps']:g}"
        L.append(f"| {METHOD_LABELS[x['method']]} | {tol} | {_fmt(x['atol'])} | {x['steps']} | "
                 f"{x['time_s'] * 1e3:.3g} | {x['error']:.3g} |")
    L += ["", "Steps: the integrator's internal steps (RK4: steps per output interval × intervals). "
          "Data: `work_precision.csv`.", ""]
    return L


def _report_models(r: dict) -> list[str]:
    """## Model choices: how the configurations were measured, the table and its notes."""
    L = ["## Model choices", "", "![models](models.png)", "",
         f"Each configuration is prepared, derived, generated and compiled into a fresh cache directory (so the "
         f"build times are real, not cache hits) and simulated with the scene's own settings "
         f"({_opt_text(r['own_options'])}). "
         f"*error* is against the reference of the scene's own configuration. Each other configuration of a free "
         f"body starts from the scene's physical initial state: the positions and velocities of the body's "
         f"nodes, fitted by mass-weighted least squares in its coordinates (exact for a complete basis; "
         f"models.csv gives the fit's residuals, map_position_residual in m and map_velocity_residual relative "
         f"to the largest node speed, and a note marks a fit that misses). Frames that carry the same physics "
         f"agree to about the integration error; other mode counts (or frames that change what the body is, "
         f"e.g. the origin the prescribed motion drives) differ by their modelling error. *force eval* is one "
         f"evaluation of the compiled `force` function (mass-matrix right-hand side): one call of "
         f"`force.map({N_EVAL})` over states drawn from the trajectory, best of 5, divided by {N_EVAL} "
         f"(CasADi's serial map loop included).", "",
         "| configuration | modes | ops | force instr. | C [kB] | derive [s] | compile [s] | force eval [ns] "
         "| sim [ms] | steps | error |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for m in r["models"]:
        comp = "cached" if m["reused"] else _fmt(m["compile_s"], ".2f")
        der = "cached" if m["reused"] else _fmt(m["derive_s"], ".2f")
        err = _fmt(m["error"])
        if m["note"]:
            notes.append(f"{m['label']}: {m['note']}")
            err += f" [{len(notes)}]"
        L.append(f"| {m['label']} | {m['n_modes']} | {m['total_ops']} | {m['force_instructions']} | "
                 f"{m['c_bytes'] / 1024:.0f} | {der} | {comp} | {m['eval_force_s'] * 1e9:.0f} | "
                 f"{m['sim_time_s'] * 1e3:.3g} | {m['steps']} | {err} |")
    L += [""] + [f"[{i}] {n}  " for i, n in enumerate(notes, start=1)] + ([""] if notes else [])
    L += ["modes: modal coordinates of the model (Tisserand adds its rotation fields); ops: operations of the "
          "sympy equations (`counts.total_ops` of the manifest); force instr.: CasADi instructions of the "
          "`force` function; derive/compile: wall time of the build stages. Data: `models.csv`.", ""]
    return L


def _report_skipped(skipped: list) -> list[str]:
    """## Skipped: the runs that failed or diverged, with why (nothing if none)."""
    if not skipped:
        return []
    return ["## Skipped", ""] + [f"* {stage}: {what}: {why}" for stage, what, why in skipped] + [""]
