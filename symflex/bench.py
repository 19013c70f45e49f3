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

import csv
import io
import logging
import os
import platform
import statistics
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from .codegen import BuildError, write_atomic
from .frames import FRAMES
from .pipeline import build, parameter_vector, prepare
from .run import load_model, simulate_scene
from .scene import Scene
from .simulate import Options, SimulationError, SimulationResult
from .validate import SceneError

log = logging.getLogger(__name__)

REF_RTOL = 1e-12          # the reference solution
CHECK_RTOL = 1e-13        # ... and the runs its error is estimated against
REF_METHODS = ("adams", "idas")   # the reference's method (the first that succeeds); checks use both
REF_MAX_STEPS = 10 ** 6   # max_num_steps of the reference and its checks
ATOL_FACTOR = 1e-2        # atol = rtol * ATOL_FACTOR * state scale
MAX_BEAM_MODES = 40       # what the scene validator allows per plane
DIVERGED = 1.0            # a relative error above this is a diverged run, left out of the diagram
N_EVAL = 10000            # states per timed call of the mapped force function
METHOD_LABELS = {"idas": "IDAS (BDF)", "cvodes": "CVODES (BDF)", "adams": "CVODES (Adams)", "rk": "RK4 (fixed step)"}


@dataclass(frozen=True)
class Settings:
    tolerances: tuple
    rk_steps: tuple
    repeats: int
    mode_counts: tuple


FULL = Settings(tolerances=(1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10), rk_steps=(1, 2, 4, 8, 16, 32),
                repeats=5, mode_counts=(1, 2, 4, 8))
QUICK = Settings(tolerances=(1e-3, 1e-4, 1e-6, 1e-8, 1e-10), rk_steps=(1, 4, 16), repeats=3, mode_counts=(1, 2))


def relative_error(y: np.ndarray, y_ref: np.ndarray) -> float:
    """max |y - y_ref| / max |y_ref| over the output grid (absolute if y_ref is identically zero)."""
    scale = float(np.abs(y_ref).max())
    err = float(np.abs(np.asarray(y) - y_ref).max())
    return err / scale if scale > 0 else err


def state_scale(x: np.ndarray) -> float:
    """The median over the states of max_t |x_i(t)| (1.0 if that is zero)."""
    s = float(np.median(np.abs(x).max(axis=0)))
    return s if s > 0 and np.isfinite(s) else 1.0


def tolerance_options(method: str, rtol: float, scale: float, max_num_steps: int) -> Options:
    return Options(method, rtol, rtol * ATOL_FACTOR * scale, max_num_steps=max_num_steps)


def _timed(prep, b, opt: Options, repeats: int) -> tuple[SimulationResult, float]:
    """Run ``repeats`` times; the last result and the median integration wall time."""
    times, res = [], None
    for _ in range(repeats):
        res = simulate_scene(prep, b, opt)
        times.append(res.stats["wall_time_s"])
    return res, statistics.median(times)


def _steps(res: SimulationResult, opt: Options) -> int:
    if opt.method == "rk":
        return opt.rk_steps * (len(res.t) - 1)
    return int(res.stats.get("nsteps", -1))


def force_eval_time(b, prep, res: SimulationResult, n: int = N_EVAL, seed: int = 0) -> float:
    """Seconds per evaluation of the compiled ``force`` function.

    One call of ``force.map(n)`` (CasADi's serial map: a C loop over the
    external function) on n states drawn from the trajectory ``res`` with a
    1e-3 relative perturbation; inputs are converted to ``casadi.DM`` before
    the clock starts; best of 5 calls, divided by n.
    """
    model = load_model(b)
    f = model.function("force")
    p = parameter_vector(prep, model.layout)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(res.t), n)
    X = res.x[idx].T
    X = X * (1 + 1e-3 * rng.standard_normal(X.shape))
    args = [ca.DM(res.t[idx].reshape(1, -1)), ca.DM(X), ca.DM(np.tile(p.reshape(-1, 1), (1, n)))]
    fm = f.map(n)
    fm.call(args)  # warm-up
    best = np.inf
    for _ in range(5):
        tic = time.perf_counter()
        fm.call(args)
        best = min(best, time.perf_counter() - tic)
    return best / n


def _variants(scene: Scene, settings: Settings):
    """(label, frame, modes-setting, scene) for the model axis; the scene's own configuration first."""
    body = scene.bodies[0]
    own_modes = body.source.get("n_modes")
    out = [("scene", body.frame, own_modes, scene)]
    for fr in FRAMES:
        if fr != body.frame:
            out.append((f"frame {fr}", fr, own_modes, replace(scene, bodies=(replace(body, frame=fr),))))
    if body.source_type in ("beam", "lumped") and "n_modes" in body.source:
        cap = MAX_BEAM_MODES if body.source_type == "beam" else None
        for k in settings.mode_counts:
            if k == own_modes or (cap is not None and k > cap):
                continue
            src = dict(body.source, n_modes=k)
            out.append((f"modes {k}", body.frame, k, replace(scene, bodies=(replace(body, source=src),))))
    src = body.source
    if (body.source_type == "beam" and src.get("geometric_stiffening") and len(src.get("planes", ())) == 1
            and not src.get("axial_modes")):   # the other stiffening order (docs/stiffening.md)
        other = 2 if src.get("stiffening_order", 2) == 4 else 4
        src2 = {k: v for k, v in src.items() if k != "stiffening_order"} | ({"stiffening_order": 4} if other == 4 else {})
        out.append((f"stiffening order {other}", body.frame, own_modes,
                    replace(scene, bodies=(replace(body, source=src2),))))
    return out


def _loadavg() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


def _fmt(v, spec=".3g"):
    return "-" if v is None else format(v, spec)


def bench_scene(scene: Scene, out, quick: bool = False, target_error: float = 1e-4, output: str | None = None,
                progress=None) -> dict:
    """Benchmark ``scene``; write report.md, work_precision.{csv,png}, models.{csv,png} into ``out``.

    Returns a dict with the keys ``output``, ``state_scale``, ``reference``,
    ``work_precision`` (rows), ``models`` (rows), ``skipped``,
    ``recommendation``, ``settings``, ``timings_s`` and ``files``.
    """
    say = progress or (lambda msg: None)
    tic_all = time.perf_counter()
    load0 = _loadavg()
    settings = QUICK if quick else FULL
    if not (target_error > 0):
        raise ValueError(f"--target-error: must be > 0, got {target_error!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sim = scene.simulation
    names = [o.name for o in scene.outputs]
    if not names:
        raise ValueError("bench: the scene has no outputs; add one under outputs:")
    output = output or names[0]
    if output not in names:
        raise ValueError(f"--output: the scene has outputs {', '.join(names)}, got {output!r}")
    skipped = []
    with tempfile.TemporaryDirectory(prefix=".bench-cache-", dir=out) as cache:
        cache = Path(cache)
        say(f"building the scene's model ({scene.bodies[0].frame} frame) in a fresh cache")
        prep = prepare(scene)
        b = build(prep, cache, say)
        own_opt = Options(sim.integrator, sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps)
        say(f"pilot run ({sim.integrator}, rtol {sim.rtol:g}, atol {sim.atol:g}) for the state scale")
        pilot = simulate_scene(prep, b, own_opt)
        scale = state_scale(pilot.x)
        mns = sim.max_num_steps

        # the reference (CVODES-Adams, the most accurate per step at tight tolerances; IDAS if Adams fails)
        # and its error estimate: the largest distance to a 10x tighter run of each BDF/Adams family
        ref = ref_opt = None
        for m in REF_METHODS:
            ref_opt = tolerance_options(m, REF_RTOL, scale, REF_MAX_STEPS)
            say(f"reference: {m} rtol {REF_RTOL:g}, atol {ref_opt.atol:.3g}")
            try:
                ref = simulate_scene(prep, b, ref_opt)
                break
            except SimulationError as e:
                skipped.append(("reference", f"{m} rtol {REF_RTOL:g}", str(e)))
                say(f"  failed: {e}")
        if ref is None:
            raise SimulationError("bench: no integrator computed the reference solution at rtol "
                                  f"{REF_RTOL:g}; see the messages above")
        y_ref = ref.output(output)
        checks = {}
        for m in REF_METHODS:
            label = f"{m} rtol {CHECK_RTOL:g}"
            say(f"checking the reference against {label}")
            try:
                res = simulate_scene(prep, b, tolerance_options(m, CHECK_RTOL, scale, REF_MAX_STEPS))
                checks[label] = relative_error(res.output(output), y_ref)
            except SimulationError as e:
                checks[label] = None
                skipped.append(("reference check", label, str(e)))
        finite = [v for v in checks.values() if v is not None]
        if not finite:
            raise SimulationError("bench: no run could check the reference solution")
        reference = {"method": ref_opt.method, "rtol": REF_RTOL, "atol": ref_opt.atol, "steps": _steps(ref, ref_opt),
                     "time_s": ref.stats["wall_time_s"], "error_estimate": max(finite), "checks": checks,
                     "t": ref.t, "y": y_ref, "max_abs": float(np.abs(y_ref).max())}
        y0_ref = float(pilot.output(output)[0])

        # 1. work-precision
        wp = []
        cases = [(m, tolerance_options(m, r, scale, mns)) for m in ("idas", "cvodes", "adams")
                 for r in settings.tolerances]
        cases += [("rk", Options("rk", rk_steps=k, max_num_steps=mns)) for k in settings.rk_steps]
        for m, opt in cases:
            what = f"rk_steps {opt.rk_steps}" if m == "rk" else f"rtol {opt.rtol:g}"
            say(f"work-precision: {m} {what} ({settings.repeats} repeats)")
            try:
                res, t_med = _timed(prep, b, opt, settings.repeats)
            except SimulationError as e:
                skipped.append(("work-precision", f"{m} {what}", str(e)))
                say(f"  skipped: {e}")
                continue
            err = relative_error(res.output(output), y_ref)
            if not err <= DIVERGED:
                skipped.append(("work-precision", f"{m} {what}", f"diverged: relative error {err:.3g} "
                                "(finite, but the result is meaningless; for rk: the step is too large)"))
                say(f"  diverged: error {err:.3g}")
                continue
            wp.append({"method": m, "rtol_or_steps": opt.rk_steps if m == "rk" else opt.rtol,
                       "atol": None if m == "rk" else opt.atol, "steps": _steps(res, opt), "time_s": t_med,
                       "error": err, "options": opt})

        # 2. the model axis
        models = []
        for label, frame, n_set, sc in _variants(scene, settings):
            try:
                if label == "scene":
                    vprep, vb = prep, b
                else:
                    vprep = prepare(sc)
                    if any(r["digest"] == vprep.digest for r in models):
                        continue
                    say(f"model axis: {label}")
                    vb = build(vprep, cache, lambda m, _l=label: say(f"  {_l}: {m}"))
                say(f"model axis: {label}: timing the force function and the simulation")
                vres, vt = _timed(vprep, vb, own_opt, settings.repeats)
                ev = force_eval_time(vb, vprep, vres)
            except SceneError as e:
                skipped.append(("model axis", label, str(e)))
                continue
            except (BuildError, SimulationError) as e:
                skipped.append(("model axis", label, str(e)))
                say(f"  skipped: {e}")
                continue
            fn = {f["key"]: f for f in vb.manifest.get("functions", [])}
            y0 = float(vres.output(output)[0])
            note = ""
            if scene.motion.kind == "prescribed" and (frame == "attached") != (scene.bodies[0].frame == "attached"):
                note = ("a different system: the prescribed motion drives the frame origin, and this frame puts "
                        "the origin elsewhere (attached: the source's origin; the others: the centre of mass)")
            elif abs(y0 - y0_ref) > 1e-9 * max(abs(y0_ref), reference["max_abs"], 1e-300):
                note = (f"starts elsewhere: {output}(0) = {y0:.6g}, not {y0_ref:.6g} (initial.modes are "
                        "coordinates of this configuration's own modes)")
            tm = dict(vb.timings)
            if label == "scene":
                label = f"scene ({frame}, modes {n_set if n_set is not None else 'all'})"
            models.append({
                "label": label, "frame": frame, "modes_setting": n_set,
                "n_modes": vprep.structure.n_modes, "digest": vprep.digest,
                "total_ops": vb.manifest.get("counts", {}).get("total_ops"),
                "force_instructions": fn.get("force", {}).get("instructions"),
                "c_bytes": vb.manifest.get("c_bytes"), "reused": vb.reused,
                "derive_s": tm.get("derive_s"), "lower_s": tm.get("lower_s"),
                "generate_s": tm.get("generate_s"), "compile_s": tm.get("compile_s"),
                "eval_force_s": ev, "sim_time_s": vt, "steps": _steps(vres, own_opt),
                "error": relative_error(vres.output(output), y_ref), "note": note})

        # 3. recommendation
        ok = [r for r in wp if r["error"] <= target_error]
        rec = {"target_error": target_error, "met": bool(ok)}
        if ok:
            best = min(ok, key=lambda r: r["time_s"])
        else:
            best = min(wp, key=lambda r: r["error"]) if wp else None
        if best is not None:
            say(f"re-running the recommendation: {best['method']} {best['rtol_or_steps']:g}")
            rr = simulate_scene(prep, b, best["options"])
            rec.update(method=best["method"], rtol_or_steps=best["rtol_or_steps"], atol=best["atol"],
                       time_s=best["time_s"], error=best["error"], options=best["options"],
                       rerun_error=relative_error(rr.output(output), y_ref),
                       rerun_time_s=rr.stats["wall_time_s"])

    total = time.perf_counter() - tic_all
    result = {"scene": scene.name, "output": output, "state_scale": scale, "reference": reference,
              "work_precision": wp, "models": models, "skipped": skipped, "recommendation": rec,
              "settings": settings, "quick": quick, "n_output": len(ref.t), "t_end": sim.t_end,
              "own_options": own_opt, "timings_s": {"total_s": total}, "load_average": (load0, _loadavg())}
    say("writing the report")
    files = {"work_precision_csv": out / "work_precision.csv", "models_csv": out / "models.csv",
             "work_precision_png": out / "work_precision.png", "models_png": out / "models.png",
             "report": out / "report.md"}
    write_atomic(files["work_precision_csv"], work_precision_csv(wp))
    write_atomic(files["models_csv"], models_csv(models))
    plot_work_precision(result, files["work_precision_png"])
    plot_models(result, files["models_png"])
    result["timings_s"]["total_s"] = time.perf_counter() - tic_all
    write_atomic(files["report"], report_markdown(result))
    result["files"] = files
    say(f"done in {result['timings_s']['total_s']:.1f} s")
    return result


WP_COLUMNS = ["method", "rtol_or_steps", "steps", "time_s", "error"]
MODEL_COLUMNS = ["label", "frame", "modes_setting", "n_modes", "total_ops", "force_instructions", "c_bytes",
                 "derive_s", "lower_s", "generate_s", "compile_s", "eval_force_s", "sim_time_s", "steps", "error",
                 "note"]


def _csv(rows, cols) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (repr(float(r[c])) if isinstance(r[c], float) else r[c])
                    for c in cols])
    return buf.getvalue()


def work_precision_csv(rows) -> str:
    return _csv(rows, WP_COLUMNS)


def models_csv(rows) -> str:
    return _csv([dict(r, compile_s="cached" if r["reused"] else r["compile_s"]) for r in rows], MODEL_COLUMNS)


def _savefig(fig, path: Path) -> None:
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
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    floor = 1e-17
    for m, marker in (("idas", "o"), ("cvodes", "s"), ("adams", "^"), ("rk", "D")):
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


def _opt_text(o: Options) -> str:
    if o.method == "rk":
        return f"rk (RK4), rk_steps {o.rk_steps} per output interval"
    return f"{o.method}, rtol {o.rtol:g}, atol {o.atol:.3g}"


def report_markdown(r: dict) -> str:
    ref, rec, st, o = r["reference"], r["recommendation"], r["settings"], r["own_options"]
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
    L += ["## Recommendation", ""]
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
    L += ["## Definitions", "",
          f"* **error**: max over the output grid of |y − y_ref| divided by max |y_ref| "
          f"(= {ref['max_abs']:.6g}); a relative error of the whole output history.",
          f"* a run whose error exceeds {DIVERGED:g} (off by more than the output's own size) counts as diverged "
          "and is listed under Skipped, as are runs the integrator gave up on.",
          "* **time**: median over the repeats of the wall time of the integrator call "
          "(`stats['wall_time_s']`): no derivation, compilation, integrator set-up or output evaluation.",
          f"* **atol** = rtol × {ATOL_FACTOR:g} × s, with the state scale s = {r['state_scale']:.4g}: the median over "
          f"the states of max_t |x_i(t)| in a run with the scene's own settings ({_opt_text(o)}).",
          f"* **reference**: {ref['method']} at rtol {ref['rtol']:g}, atol {ref['atol']:.3g} ({ref['steps']} steps, "
          f"{ref['time_s'] * 1e3:.3g} ms). Its error is estimated at **{ref['error_estimate']:.3g}**, the largest "
          f"of its relative distances (same metric) to runs at rtol {CHECK_RTOL:g}: "
          + "; ".join(f"{k}: {_fmt(v)}" for k, v in ref["checks"].items()) + ".", ""]
    wp = r["work_precision"]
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
    L += ["## Model choices", "", "![models](models.png)", "",
          f"Each configuration is prepared, derived, generated and compiled into a fresh cache directory (so the "
          f"build times are real, not cache hits) and simulated with the scene's own settings ({_opt_text(o)}). "
          f"*error* is against the reference of the scene's own configuration: frames that carry the same physics "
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
    if r["skipped"]:
        L += ["## Skipped", ""]
        L += [f"* {stage}: {what}: {why}" for stage, what, why in r["skipped"]]
        L.append("")
    return "\n".join(L)
