"""The model axis of ``symflex bench`` (:mod:`symflex.bench`): the scene under other frames, mode counts and
stiffening orders, each built into a fresh cache and measured.

Per configuration: operation counts and code size (from the build manifest), build times, the time of one
evaluation of the compiled ``force`` function, the simulation time at the scene's own settings and the error
against the reference of the scene's own configuration.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import NamedTuple

import casadi as ca
import numpy as np

from .bench_common import MAX_BEAM_MODES, N_EVAL, BenchRun, Settings, relative_error, steps_taken, timed_runs
from .codegen import BuildError
from .frames import FRAMES
from .pipeline import build, parameter_vector, prepare
from .run import load_model
from .scene import Scene
from .simulate import SimulationError, SimulationResult, input_values
from .validate import SceneError


def model_axis(run: BenchRun, reference: dict) -> list[dict]:
    """One row per distinct model of :func:`variants` that builds and runs, the scene's own first."""
    models = []
    y0_ref = float(run.pilot.output(run.output)[0])
    for label, frame, n_set, sc in variants(run.scene, run.settings):
        try:
            measured = _measure_variant(run, label, sc, models)
        except SceneError as e:
            run.skipped.append(("model axis", label, str(e)))
            continue
        except (BuildError, SimulationError) as e:
            run.skipped.append(("model axis", label, str(e)))
            run.say(f"  skipped: {e}")
            continue
        if measured is not None:
            models.append(_model_row(run, reference, y0_ref, label, frame, n_set, measured))
    return models


class _Measurement(NamedTuple):
    """One variant's model and timings."""

    prep: object                # pipeline.Prepared
    build: object               # pipeline.Build
    result: SimulationResult    # the last of the timed runs at the scene's own settings
    sim_time_s: float           # their median integration time
    eval_force_s: float         # seconds per evaluation of the force function (force_eval_time)
    mapped: object = None       # frame_map.MappedState: the scene's initial state in this model (None: its own)


def _measure_variant(run: BenchRun, label: str, sc: Scene, models: list[dict]) -> _Measurement | None:
    """Build the variant ``sc`` in the fresh cache, time its simulation and its force function.

    None if the variant is a model already in ``models`` (the same digest).
    """
    if label == "scene":
        vprep, vb = run.prep, run.b
    else:
        vprep = prepare(sc)
        if any(r["digest"] == vprep.digest for r in models):
            return None
        run.say(f"model axis: {label}")
        vb = build(vprep, run.cache, lambda m, _l=label: run.say(f"  {_l}: {m}"))
    mapped = None if label == "scene" else mapped_initial_state(run, vprep, vb)
    run.say(f"model axis: {label}: timing the force function and the simulation")
    if mapped is None:
        vres, vt = timed_runs(vprep, vb, run.own_opt, run.settings.repeats)
    else:   # from the scene's physical initial state (the same material-point motion)
        vres, vt = _timed_runs_from(vprep, vb, run.own_opt, run.settings.repeats, mapped.x0)
    ev = force_eval_time(vb, vprep, vres)
    return _Measurement(vprep, vb, vres, vt, ev, mapped)


def mapped_initial_state(run: BenchRun, vprep, vb):
    """The scene's initial state (its consistent x0) carried into the variant's model through the body's
    material points (:func:`symflex.frame_map.map_state`); None where that does not apply (not one free
    root body: a prescribed motion or joints drive the frame, and the variant keeps the scene's initial
    block)."""
    from .frame_map import map_state
    if len(run.scene.bodies) != 1 or run.scene.motion.kind != "free":
        return None
    src, dst = load_model(run.b), load_model(vb)
    project = None
    if vprep.structure.constraint_axes:
        p = parameter_vector(vprep, dst.layout)
        f = dst.function("tisserand_project")
        def project(x, f=f, p=p, m=dst):
            return np.array(f(0.0, x, p, m.u_or_default(0.0, p))).ravel()
    return map_state(run.prep, src.layout, run.pilot.x[0], vprep, dst.layout, project)


def _timed_runs_from(prep, b, opt, repeats: int, x0) -> tuple[SimulationResult, float]:
    """As :func:`symflex.bench_common.timed_runs`, from the initial state ``x0``."""
    import statistics

    from .run import simulate_scene
    times, res = [], None
    for _ in range(repeats):
        res = simulate_scene(prep, b, opt, x0=x0)
        times.append(res.stats["wall_time_s"])
    return res, statistics.median(times)


def _model_row(run: BenchRun, reference: dict, y0_ref: float, label: str, frame: str, n_set,
               measured: _Measurement) -> dict:
    """The row of models.csv of one measured variant (the build manifest's counts, sizes and timings)."""
    vprep, vb, vres, vt, ev, mapped = measured
    # the build manifest, read as a dict: .get("functions"), .get("counts"), .get("c_bytes")
    fn = {f["key"]: f for f in vb.manifest.get("functions", [])}
    y0 = float(vres.output(run.output)[0])
    note = _model_note(run, reference, frame, y0, y0_ref, mapped)
    tm = dict(vb.timings)
    if label == "scene":
        label = f"scene ({frame}, modes {n_set if n_set is not None else 'all'})"
    return {
        "label": label, "frame": frame, "modes_setting": n_set,
        "n_modes": vprep.structure.n_modes, "digest": vprep.digest,
        "total_ops": vb.manifest.get("counts", {}).get("total_ops"),
        "force_instructions": fn.get("force", {}).get("instructions"),
        "c_bytes": vb.manifest.get("c_bytes"), "reused": vb.reused,
        "derive_s": tm.get("derive_s"), "lower_s": tm.get("lower_s"),
        "generate_s": tm.get("generate_s"), "compile_s": tm.get("compile_s"),
        "eval_force_s": ev, "sim_time_s": vt, "steps": steps_taken(vres, run.own_opt),
        "error": relative_error(vres.output(run.output), reference["y"]), "note": note,
        "map_position_residual": None if mapped is None else mapped.position_residual,
        "map_velocity_residual": None if mapped is None else mapped.velocity_residual / max(mapped.velocity_scale, 1e-300)}


def _model_note(run: BenchRun, reference: dict, frame: str, y0: float, y0_ref: float, mapped=None) -> str:
    """Why a variant's error is not an integration error: another system, or another initial state ("" if
    neither)."""
    scene, output = run.scene, run.output
    if scene.motion.kind == "prescribed" and (frame == "attached") != (scene.bodies[0].frame == "attached"):
        return ("a different system: the prescribed motion drives the frame origin, and this frame puts "
                "the origin elsewhere (attached: the source's origin; the others: the centre of mass)")
    if mapped is not None and mapped.velocity_residual > 1e-9 * max(mapped.velocity_scale, 1e-300):
        return (f"the scene's initial state is not representable in this basis: the mapped state misses the "
                f"nodes' positions by up to {mapped.position_residual:.3g} m and their velocities by up to "
                f"{mapped.velocity_residual:.3g} m/s (of {mapped.velocity_scale:.3g} m/s)")
    if abs(y0 - y0_ref) > 1e-9 * max(abs(y0_ref), reference["max_abs"], 1e-300):
        return (f"starts elsewhere: {output}(0) = {y0:.6g}, not {y0_ref:.6g} (initial.modes are "
                "coordinates of this configuration's own modes)")
    return ""


def variants(scene: Scene, settings: Settings):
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
    U = input_values(model, res.t[idx], p).T
    args = [ca.DM(res.t[idx].reshape(1, -1)), ca.DM(X), ca.DM(np.tile(p.reshape(-1, 1), (1, n))), ca.DM(U)]
    fm = f.map(n)
    fm.call(args)  # warm-up
    best = np.inf
    for _ in range(5):
        tic = time.perf_counter()
        fm.call(args)
        best = min(best, time.perf_counter() - tic)
    return best / n
