"""``symflex run``: prepare, build (or reuse), simulate, write results."""

from __future__ import annotations

import csv
import io
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .codegen import atomic_output
from .initial import consistent_x0 as _consistent, initial_state
from .model import Layout
from .pipeline import Build, Prepared, build, describe_bodies, parameter_vector, prepare
from .scene import Scene
from .outdir import RunOutput
from .ranges import check_ranges
from .simulate import LoadedModel, Options, SimulationError, SimulationResult, integrate

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunResult:
    prepared: Prepared
    build: Build
    result: SimulationResult
    summary: dict
    files: dict


_LOADED: dict = {}


def load_model(b: Build) -> LoadedModel:
    """The compiled model of a build, loaded once per library and digest in a process (its loaded
    functions and integration loops are reused by later simulations)."""
    key = (str(b.library), b.manifest.digest)
    if key not in _LOADED:
        _LOADED[key] = LoadedModel(b.library, b.manifest.name, b.manifest.layout,
                                   finite_differences=finite_difference_keys(b.manifest))
    return _LOADED[key]


def finite_difference_keys(manifest) -> frozenset:
    """The integrators' functions whose Jacobians the library does not hold (differentiated by finite
    differences when loaded)."""
    have = {row.key for row in manifest.functions}
    return frozenset(k for k in ("dae", "ode") if f"jac_{k}" not in have)


def initial_x(scene: Scene, layout: Layout) -> np.ndarray:
    """The scene's initial state in the model's state layout."""
    return initial_state(layout, scene)


def consistent_x0(prep: Prepared, model: LoadedModel, p: np.ndarray) -> np.ndarray:
    """The scene's initial state, made to satisfy the model's constraints (loop closure fitted, the
    Tisserand condition projected)."""
    return _consistent(model, prep.scene, initial_x(prep.scene, model.layout), p)


def simulate_scene(prep: Prepared, b: Build, options: Options | None = None, x0=None, u=None) -> SimulationResult:
    """Simulate a built scene over its output grid; ``u`` as for :func:`symflex.simulate.integrate` (None:
    the inputs follow their scene defaults)."""
    sim = prep.scene.simulation
    options = options or Options(sim.integrator, sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps)
    model = load_model(b)
    p = parameter_vector(prep, model.layout)
    if x0 is None:
        x0 = consistent_x0(prep, model, p)
    grid = np.linspace(0.0, sim.t_end, sim.n_output)
    return integrate(model, x0, p, grid, options, u=u)


def run_scene(scene: Scene, out: Path | None = None, cache: Path | None = None, progress=None,
              plot: bool = True) -> RunResult:
    """Everything ``symflex run`` does, as one call.

    ``out`` is checked first (symflex.outdir: it must be a writable directory), the files are written
    into a private staging directory and published together at the end. A failed integration, or a
    physically impossible result (symflex.ranges), writes ``results.partial.csv`` (the trajectory up
    to the failure) and ``summary.json`` with ``"status": "failed"``, then raises SimulationError
    with the reason in words (symflex.failure.explain); warnings go into ``summary["warnings"]``.
    """
    stage = RunOutput(out) if out is not None else None
    try:
        return _run_scene(scene, stage, cache, progress, plot)
    finally:
        if stage is not None:
            stage.discard()


def _run_scene(scene: Scene, stage, cache, progress, plot: bool) -> RunResult:
    say = progress or (lambda msg: None)
    tic = time.perf_counter()
    prep = prepare(scene, cache, say)
    for line in describe_bodies(prep):
        say(line)
    b = build(prep, cache, say)
    # progress: before and after (the integration runs in compiled loops; reporting inside them would
    # put Python, or a re-initialised integrator per chunk, into the loop)
    sim = scene.simulation
    say(f"integrating 0 .. {sim.t_end:g} s with {sim.integrator} ({sim.n_output} output times)")
    try:
        res = simulate_scene(prep, b)
    except SimulationError as e:
        raise _failed(stage, prep, e) from None
    say(f"integrated t = {float(res.t[-1]):g} s of {sim.t_end:g} s in {res.stats.get('wall_time_s', 0.0):.3g} s")
    warnings, impossible = check_ranges(prep, res)
    if impossible is not None:
        k = int(np.searchsorted(res.t, impossible[1]))     # the output times before the impossible one
        raise _failed(stage, prep, SimulationError(impossible[0], SimulationResult(
            res.t[:k], res.x[:k], res.y[:k], res.layout, res.stats) if k else None)) from None
    for w in warnings:
        log.warning("%s", w)
        say(f"warning: {w}")
    units = result_units(prep, res.layout.y)
    counts = json.loads(json.dumps(b.manifest.counts, default=dict))   # plain dicts (the manifest's are frozen)
    summary = {
        "scene": scene.name, "status": "ok", "warnings": warnings, "bodies": body_summaries(prep, counts),
        "n_bodies": len(prep.parts), "n_modes": sum(pt.structure.n_modes for pt in prep.parts),
        "build": {"directory": str(b.directory), "reused": b.reused, "digest": prep.digest},
        "timings_s": dict(prep.timings, **b.timings, integrate_s=res.stats.get("wall_time_s")),
        "integrator": res.stats, "counts": counts.get("total", counts),
        "effects": effects_summary(prep),
        "inputs": {i.name: dict(i.to_dict(), default=i.default_text) for i in scene.inputs},
        "outputs": {nm: {"final": float(res.y[-1, i]), "min": float(res.y[:, i].min()), "max": float(res.y[:, i].max()),
                         "unit": unit} for i, (nm, unit) in enumerate(zip(res.layout.y, units))},
    }
    files = {}
    if stage is not None:
        stage.write("results.csv", results_csv(res, units))
        if plot:
            plot_outputs(res, stage.path("outputs.png"), title=scene.name, units=units)
        summary["timings_s"]["total_s"] = time.perf_counter() - tic
        stage.write("summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
        done = stage.publish()
        files = {key: done[name] for key, name in (("csv", "results.csv"), ("png", "outputs.png"),
                                                   ("summary", "summary.json")) if name in done}
    else:
        summary["timings_s"]["total_s"] = time.perf_counter() - tic
    return RunResult(prep, b, res, summary, files)


def _failed(stage, prep: Prepared, err: SimulationError) -> SimulationError:
    """A failed run: the reason in words; with an output directory, ``results.partial.csv`` (the
    trajectory up to the failure) and ``summary.json`` (``"status": "failed"``), published."""
    from .failure import explain
    reason = explain(err, prep)
    part = err.partial
    reached = float(part.t[-1]) if part is not None and len(part.t) else None
    summary = {"scene": prep.scene.name, "status": "failed", "warnings": [],
               "failure": {"reason": reason, "time_reached_s": reached, "t_end_s": prep.scene.simulation.t_end,
                           "partial_rows": 0 if part is None else len(part.t)}}
    if stage is not None:
        if part is not None and len(part.t):
            stage.write("results.partial.csv", results_csv(part, result_units(prep, part.layout.y)))
        stage.write("summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
        done = stage.publish()
        if "results.partial.csv" in done:
            reason += f" The trajectory up to t = {reached:.6g} s is in {done['results.partial.csv']}."
    return SimulationError(reason, part)


def body_summaries(prep: Prepared, counts: dict | None = None) -> dict:
    """Per body: its source, joint, frame, modes, frequencies, effects and equation counts."""
    from .system import joints
    js = joints(prep.scene)
    per = (counts or {}).get("bodies", {})
    out = {}
    for pt in prep.parts:
        name, j = pt.spec.name, js[pt.spec.name]
        f = pt.body.frequencies_hz
        out[name] = {"source": pt.spec.source_type, "frame": pt.structure.frame, "n_modes": pt.structure.n_modes,
                     "joint": j.type, "parent": j.parent,
                     "frequencies_hz": [float(v) for v in (f if f is not None else [])],
                     "effects": prep.body_effects[name].to_dict(), "counts": per.get(name, {})}
    return out


def effects_summary(prep: Prepared) -> dict:
    """The effect decisions: the body's report in a one-body scene, per body otherwise."""
    if prep.effects is not None:
        return prep.effects.to_dict()
    return {"mode": prep.scene.effects.mode, "bodies": {k: v.to_dict() for k, v in prep.body_effects.items()}}


def result_units(prep: Prepared, names) -> list:
    """The unit of each output in ``names`` (symflex.units; ``"1"``: dimensionless)."""
    from .units import output_units
    by = dict(zip((o.name for o in prep.scene.outputs),
                  output_units(prep.scene, {pt.spec.name: pt.structure for pt in prep.parts})))
    return [by.get(nm) for nm in names]


def results_csv(res: SimulationResult, units=None) -> str:
    """The CSV of a result: a header ``t [s], <output> [<unit>], ...`` (symflex.units; docs/scenes.md,
    outputs), then one row per output time with every digit of each float."""
    from .units import label
    units = list(units) if units is not None else [None] * len(res.layout.y)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([label("t", "s"), *(label(nm, u) for nm, u in zip(res.layout.y, units))])
    for i, t in enumerate(res.t):
        w.writerow([repr(float(t)), *(repr(float(v)) for v in res.y[i])])
    return buf.getvalue()


def plot_outputs(res: SimulationResult, path: Path, title: str = "", units=None) -> None:
    """One panel per output against t, each axis labelled ``name [unit]``, without offset notation."""
    # a Figure on the Agg canvas, without pyplot (whose import is a good part of a cached run's time)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from .units import label
    units = list(units) if units is not None else [None] * len(res.layout.y)
    names = res.layout.y or ("(no outputs)",)
    fig = Figure(figsize=(7, 1.8 * len(names) + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)
    for i, nm in enumerate(res.layout.y):
        ax = axes[i, 0]
        ax.plot(res.t, res.y[:, i], lw=1)
        ax.set_ylabel(label(nm, units[i]), fontsize=8)
        ax.ticklabel_format(axis="both", useOffset=False)     # no "1e-7+1.137836e1" offsets
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_output(Path(path), suffix=".png") as tmp:     # a private name: concurrent plots never meet
        fig.savefig(tmp, dpi=110)
