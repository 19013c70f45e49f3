"""``symflex bench``: work-precision of the integrators and the cost of the model choices.

For one scene, :func:`bench_scene` measures

1. **work-precision**: the error of the chosen output against a tight
   reference solution versus the wall time of the integration, for IDAS (BDF),
   CVODES (BDF), CVODES (Adams) over a range of tolerances and for fixed-step
   RK4 over a range of steps per output interval;
2. **the model axis**: every frame choice that applies to the scene's body
   and a few mode counts, each derived, generated and compiled into a fresh
   cache directory: operation counts, code size, build times, the time of one
   evaluation of the compiled ``force`` function, the simulation time at the
   scene's own tolerances and the error against the reference of the scene's
   own configuration;
3. **a recommendation**: the cheapest (integrator, tolerance) that meets a
   target error, re-run to confirm the error it achieves;

and writes ``report.md``, ``work_precision.{csv,png}`` and ``models.{csv,png}``
into the output directory (see docs/bench.md for how to read them).

Definitions (also stated in the report):

* error = max over the output grid of |y - y_ref|, divided by max |y_ref|
  (the absolute error if y_ref is identically zero);
* time = median over repeats of ``SimulationResult.stats['wall_time_s']``, the
  wall time of the one integrator call (no derivation, build, integrator
  construction or output evaluation);
* atol = rtol * 1e-2 * s with the state scale s = the median over the states of
  max_t |x_i(t)| in a run with the scene's own integrator settings (robust both
  to a rigid angle that grows without bound and to states that stay zero);
* reference: CVODES-Adams at rtol 1e-12 (atol scaled alike; IDAS if Adams
  fails); its error is estimated as the larger of its distances to
  CVODES-Adams and to IDAS at rtol 1e-13 (a tighter run of the same method and
  an independent method).
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .bench_common import (ATOL_FACTOR, CHECK_RTOL, DIVERGED, FULL, MAX_BEAM_MODES,  # noqa: F401
                           METHOD_LABELS, N_EVAL, QUICK, REF_MAX_STEPS, REF_METHODS, REF_RTOL, BenchRun, Settings,
                           relative_error, state_scale, steps_taken, timed_runs, tolerance_options)
from .bench_models import force_eval_time, model_axis  # noqa: F401
from .bench_models import variants as _variants  # noqa: F401
from .bench_report import (MODEL_COLUMNS, WP_COLUMNS, _csv, _fmt, _opt_text, _savefig,  # noqa: F401
                           models_csv, plot_models, plot_work_precision, report_markdown, work_precision_csv)
from .codegen import write_atomic
from .pipeline import build, prepare
from .run import simulate_scene
from .progress import count
from .scene import Scene
from .simulate import Options, SimulationError, SimulationResult

log = logging.getLogger(__name__)


def bench_scene(scene: Scene, out, quick: bool = False, target_error: float = 1e-4, output: str | None = None,
                progress=None) -> dict:
    """Benchmark ``scene``; write report.md, work_precision.{csv,png}, models.{csv,png} into ``out``.

    Parameters
    ----------
    scene : Scene
        A scene with at least one output.
    out : str or Path
        The output directory (created if missing; the builds go to a temporary cache inside it).
    quick : bool
        ``QUICK`` settings instead of ``FULL``.
    target_error : float
        The error the recommendation must meet (> 0).
    output : str, optional
        The output whose error is measured (default: the scene's first).
    progress : callable, optional
        Called with one message per step.

    Returns
    -------
    dict
        The keys ``output``, ``state_scale``, ``reference``, ``work_precision`` (rows), ``models`` (rows),
        ``skipped``, ``recommendation``, ``settings``, ``timings_s`` and ``files``.
    """
    say = progress or (lambda msg: None)
    tic_all = time.perf_counter()
    load0 = _loadavg()
    settings = QUICK if quick else FULL
    out, output = _checked_arguments(scene, out, target_error, output)
    with tempfile.TemporaryDirectory(prefix=".bench-cache-", dir=out) as cache:
        run = _start(scene, output, settings, Path(cache), say)
        reference = _reference(run)
        wp = _work_precision(run, reference["y"])
        models = model_axis(run, reference)
        rec = _recommendation(run, wp, target_error, reference["y"])

    total = time.perf_counter() - tic_all
    result = {"scene": scene.name, "output": output, "state_scale": run.scale, "reference": reference,
              "work_precision": wp, "models": models, "skipped": run.skipped, "recommendation": rec,
              "settings": settings, "quick": quick, "n_output": len(reference["t"]), "t_end": scene.simulation.t_end,
              "own_options": run.own_opt, "timings_s": {"total_s": total}, "load_average": (load0, _loadavg())}
    _write_files(result, out, tic_all, say)
    return result


def _checked_arguments(scene: Scene, out, target_error: float, output: str | None) -> tuple[Path, str]:
    """The output directory (created) and the measured output; ValueError for a bad target or output."""
    if not (target_error > 0):
        raise ValueError(f"--target-error: must be > 0, got {target_error!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = [o.name for o in scene.outputs]
    if not names:
        raise ValueError("bench: the scene has no outputs; add one under outputs:")
    output = output or names[0]
    if output not in names:
        raise ValueError(f"--output: the scene has outputs {', '.join(names)}, got {output!r}")
    return out, output


def _start(scene: Scene, output: str, settings: Settings, cache: Path, say) -> BenchRun:
    """Build the scene's model in ``cache`` and run it at its own settings for the state scale."""
    sim = scene.simulation
    say(f"building the scene's model ({scene.bodies[0].frame} frame) in a fresh cache")
    prep = prepare(scene)
    b = build(prep, cache, say)
    own_opt = Options(sim.integrator, sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps)
    say(f"pilot run ({sim.integrator}, rtol {sim.rtol:g}, atol {sim.atol:g}) for the state scale")
    pilot = simulate_scene(prep, b, own_opt)
    return BenchRun(scene, output, settings, cache, prep, b, own_opt, pilot, state_scale(pilot.x), say, [])


# ---------------------------------------------------------------------------
# the reference
# ---------------------------------------------------------------------------
def _reference(run: BenchRun) -> dict:
    """The reference solution and its error estimate: the largest distance to the checks of :func:`_checks`.

    The keys ``method``, ``rtol``, ``atol``, ``steps``, ``time_s``, ``error_estimate``, ``checks``, ``t``,
    ``y`` (the reference output) and ``max_abs`` (its largest magnitude).
    """
    ref, ref_opt = _reference_run(run)
    y_ref = ref.output(run.output)
    checks = _checks(run, y_ref)
    finite = [v for v in checks.values() if v is not None]
    if not finite:
        raise SimulationError("bench: no run could check the reference solution")
    return {"method": ref_opt.method, "rtol": REF_RTOL, "atol": ref_opt.atol, "steps": steps_taken(ref, ref_opt),
            "time_s": ref.stats["wall_time_s"], "error_estimate": max(finite), "checks": checks,
            "t": ref.t, "y": y_ref, "max_abs": float(np.abs(y_ref).max())}


def _reference_run(run: BenchRun) -> tuple[SimulationResult, Options]:
    """The reference at REF_RTOL: CVODES-Adams, the most accurate per step at tight tolerances; IDAS if Adams
    fails (the methods of REF_METHODS in turn)."""
    for m in REF_METHODS:
        ref_opt = tolerance_options(m, REF_RTOL, run.scale, REF_MAX_STEPS)
        run.say(f"reference: {m} rtol {REF_RTOL:g}, atol {ref_opt.atol:.3g}")
        try:
            return simulate_scene(run.prep, run.b, ref_opt), ref_opt
        except SimulationError as e:
            run.skipped.append(("reference", f"{m} rtol {REF_RTOL:g}", str(e)))
            run.say(f"  failed: {e}")
    raise SimulationError("bench: no integrator computed the reference solution at rtol "
                          f"{REF_RTOL:g}; see the messages above")


def _checks(run: BenchRun, y_ref: np.ndarray) -> dict:
    """Label -> the reference's distance to a 10x tighter run (CHECK_RTOL) of each of REF_METHODS (None: failed)."""
    checks = {}
    for m in REF_METHODS:
        label = f"{m} rtol {CHECK_RTOL:g}"
        run.say(f"checking the reference against {label}")
        try:
            res = simulate_scene(run.prep, run.b, tolerance_options(m, CHECK_RTOL, run.scale, REF_MAX_STEPS))
            checks[label] = relative_error(res.output(run.output), y_ref)
        except SimulationError as e:
            checks[label] = None
            run.skipped.append(("reference check", label, str(e)))
    return checks


# ---------------------------------------------------------------------------
# 1. work-precision
# ---------------------------------------------------------------------------
def _work_precision(run: BenchRun, y_ref: np.ndarray) -> list[dict]:
    """One row per integrator run that succeeded and did not diverge (IDAS, CVODES, Adams and the C driver
    idas_c per rtol; RK4 per steps per output interval)."""
    mns = run.scene.simulation.max_num_steps
    # the generated C driver too where the library has the analytic Jacobian it needs (a driver that
    # cannot be built, e.g. without SUNDIALS's headers, is skipped with the reason)
    methods = ("idas", "cvodes", "adams") + (("idas_c",) if "jac_dae" in {f.key for f in run.b.manifest.functions}
                                             else ())
    cases = [(m, tolerance_options(m, r, run.scale, mns)) for m in methods for r in run.settings.tolerances]
    cases += [("rk", Options("rk", rk_steps=k, max_num_steps=mns)) for k in run.settings.rk_steps]
    rows = []
    for k, (m, opt) in enumerate(cases, 1):
        rows.append(_work_precision_row(run, m, opt, y_ref))
        count(run.say, "work-precision", k, len(cases),
              f"{m} rk_steps {opt.rk_steps}" if m == "rk" else f"{m} rtol {opt.rtol:g}")
    return [row for row in rows if row is not None]


def _work_precision_row(run: BenchRun, m: str, opt: Options, y_ref: np.ndarray) -> dict | None:
    """The timed runs of ``opt`` and their error; None (and an entry in ``skipped``) if they fail or diverge."""
    what = f"rk_steps {opt.rk_steps}" if m == "rk" else f"rtol {opt.rtol:g}"
    run.say(f"work-precision: {m} {what} ({run.settings.repeats} repeats)")
    try:
        res, t_med = timed_runs(run.prep, run.b, opt, run.settings.repeats)
    except SimulationError as e:
        run.skipped.append(("work-precision", f"{m} {what}", str(e)))
        run.say(f"  skipped: {e}")
        return None
    err = relative_error(res.output(run.output), y_ref)
    if not err <= DIVERGED:
        run.skipped.append(("work-precision", f"{m} {what}", f"diverged: relative error {err:.3g} "
                            "(finite, but the result is meaningless; for rk: the step is too large)"))
        run.say(f"  diverged: error {err:.3g}")
        return None
    return {"method": m, "rtol_or_steps": opt.rk_steps if m == "rk" else opt.rtol,
            "atol": None if m == "rk" else opt.atol, "steps": steps_taken(res, opt), "time_s": t_med,
            "error": err, "options": opt}


# ---------------------------------------------------------------------------
# 3. the recommendation, and the files
# ---------------------------------------------------------------------------
def _recommendation(run: BenchRun, wp: list[dict], target_error: float, y_ref: np.ndarray) -> dict:
    """The cheapest run meeting ``target_error`` (else the most accurate), re-run to confirm its error."""
    ok = [r for r in wp if r["error"] <= target_error]
    rec = {"target_error": target_error, "met": bool(ok)}
    if ok:
        best = min(ok, key=lambda r: r["time_s"])
    else:
        best = min(wp, key=lambda r: r["error"]) if wp else None
    if best is not None:
        run.say(f"re-running the recommendation: {best['method']} {best['rtol_or_steps']:g}")
        rr = simulate_scene(run.prep, run.b, best["options"])
        rec.update(method=best["method"], rtol_or_steps=best["rtol_or_steps"], atol=best["atol"],
                   time_s=best["time_s"], error=best["error"], options=best["options"],
                   rerun_error=relative_error(rr.output(run.output), y_ref),
                   rerun_time_s=rr.stats["wall_time_s"])
    return rec


def _write_files(result: dict, out: Path, tic_all: float, say) -> None:
    """Write the CSV tables, the diagrams and report.md into ``out``; sets ``result["files"]`` and the total
    time."""
    say("writing the report")
    files = {"work_precision_csv": out / "work_precision.csv", "models_csv": out / "models.csv",
             "work_precision_png": out / "work_precision.png", "models_png": out / "models.png",
             "report": out / "report.md"}
    write_atomic(files["work_precision_csv"], work_precision_csv(result["work_precision"]))
    write_atomic(files["models_csv"], models_csv(result["models"]))
    plot_work_precision(result, files["work_precision_png"])
    plot_models(result, files["models_png"])
    result["timings_s"]["total_s"] = time.perf_counter() - tic_all
    write_atomic(files["report"], report_markdown(result))
    result["files"] = files
    say(f"done in {result['timings_s']['total_s']:.1f} s")


def _loadavg() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:
        return None
