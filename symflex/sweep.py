"""Parameter sweeps over one build (``symflex sweep``).

A scene's ``parameters`` are run-time entries of the parameter vector (``param.<name>``), and so
are a body's invariants, so a sweep over either never rebuilds: the scene is prepared and built
once, and every point of the grid (the Cartesian product of the values given per name) is one
integration of the same library with its own p and its own consistent initial state. A body value
(``bodies[0].beam.E`` or ``beam.E``: E, rho, length, a section, a tip mass) is swept by preparing
the edited scene per point (its body stage: new invariants) and checking that its build is the
base build (the same content hash); a value that changes the structure (a mode count) is refused,
naming the part that changed. The points run in parallel worker
processes: a ``concurrent.futures`` process pool by default, or (``scheduler="dask"``) Dask,
on the running ``dask.distributed`` client if there is one (a cluster), else on Dask's process
scheduler. Each worker loads the library itself (benchmarks/bench_sweep.py compares them).

Writes ``sweep.csv`` (one row per point: the parameters, each output's final value, minimum and
maximum, the integration time), ``sweep.npz`` (t and every point's outputs) and ``sweep.png``
(each output's trajectories, one line per point).
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .codegen import write_atomic
from .progress import count
from .scene import Scene
from .validate import SceneError

SCHEDULERS = ("auto", "dask", "processes", "serial")


@dataclass(frozen=True)
class SweepResult:
    names: tuple          # swept parameter names
    points: list          # one dict name -> value per point
    t: np.ndarray
    y: np.ndarray         # (points, len(t), outputs)
    outputs: tuple
    wall_s: list          # integration time per point
    scheduler: str
    build_reused: bool


_BODY_PATH = re.compile(r"^bodies\[(\d+)\]\.(\w+)(?:\.(\w+))?$")
_BODY_KEYS = ("name", "frame", "joint", "damping_ratio", "rayleigh", "initial_modes", "initial_mode_rates")
_SHORT_PATH = re.compile(r"^(\w+)\.(\w+)$")


def body_value(scene: Scene, name: str) -> tuple[int, str, str] | None:
    """Where a swept body value lives: (body index, source key, value key), or None for a scene parameter.

    ``bodies[i].<source>.<key>`` (the key path of the scene file, e.g. ``bodies[0].beam.E``), the short
    form ``<body name>.<key>`` (e.g. ``beam.E``, ``link1.rho``) for a key of that body's source block,
    or, in a one-body scene, the bare key (``E``) when no scene parameter has that name.
    Any other key of a body (``frame``, ``joint``, ...) shapes the model and cannot be swept.
    """
    from .bodies import SOURCES
    m = _BODY_PATH.match(name)
    if m:
        i, kind, key = int(m.group(1)), m.group(2), m.group(3)
        if key is None:
            kind, key = "", kind
        if i >= len(scene.bodies):
            raise SceneError(f"--set {name}: the scene has {len(scene.bodies)} bodies (bodies[0] ... "
                             f"bodies[{len(scene.bodies) - 1}]), got bodies[{i}]")
        b = scene.bodies[i]
        if kind in SOURCES and kind != b.source_type:
            raise SceneError(f"--set {name}: body {b.name} (bodies[{i}]) is a {b.source_type} body, "
                             f"not {kind}; its values are bodies[{i}].{b.source_type}.<key>")
    else:
        m = _SHORT_PATH.match(name)
        if not m:
            return _one_body_key(scene, name)
        names = [b.name for b in scene.bodies]
        if m.group(1) not in names:
            raise SceneError(f"--set {name}: no body named {m.group(1)!r} (the bodies: {', '.join(names)})")
        i, key = names.index(m.group(1)), m.group(2)
        kind = "" if key in _BODY_KEYS else scene.bodies[i].source_type
    b = scene.bodies[i]
    if kind != b.source_type:
        raise SceneError(f"--set {name}: {kind or key} of body {b.name} is not a value of its {b.source_type} "
                         "source block; a sweep changes numbers of the source block only (a frame, joint or "
                         "damping choice shapes the model: run each choice on its own)")
    return i, kind, key


def _one_body_key(scene: Scene, name: str) -> tuple[int, str, str] | None:
    """A bare key (``E``) of a one-body scene's source block, when no scene parameter has that name."""
    from .bodies import source_module
    if name in scene.parameters or len(scene.bodies) != 1:
        return None
    b = scene.bodies[0]
    return (0, b.source_type, name) if name in source_module(b.source_type).SCENE_KEYS else None


def _values(name: str, text: str) -> list[float]:
    """``v1,v2,...`` and ``start:stop:count`` (count evenly spaced values, both ends included), mixed."""
    out = []
    for item in text.split(","):
        parts = item.split(":")
        if len(parts) not in (1, 3):
            raise SceneError(f"--set {name}: expected a number or start:stop:count, got {item.strip()!r}")
        nums = []
        for v in parts[:2] if len(parts) == 3 else parts:
            try:
                x = float(v)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise SceneError(f"--set {name}: values must be finite numbers, got {v.strip()!r}")
            nums.append(x)
        if len(parts) == 3:
            try:
                count = int(parts[2])
            except ValueError:
                count = 0
            if count < 2:
                raise SceneError(f"--set {name}: the count of start:stop:count must be an integer >= 2, got "
                                 f"{parts[2].strip()!r}")
            out += [float(x) for x in np.linspace(nums[0], nums[1], count)]
        else:
            out += nums
    return out


def parse_settings(scene: Scene, settings) -> dict:
    """``["Os=2,3,4", "beam.E=60e9:80e9:5", ...]`` -> {"Os": [2.0, 3.0, 4.0], "beam.E": [...], ...}.

    A name is a scene parameter or a body value (:func:`body_value`); values are ``v1,v2,...`` or
    ``start:stop:count`` (evenly spaced, both ends included), or both, comma-separated.
    """
    grid, seen = {}, {}
    for item in settings:
        name, sep, vals = str(item).partition("=")
        name = name.strip()
        if not sep or not name:
            raise SceneError(f"--set: expected NAME=v1,v2,... or NAME=start:stop:count, got {item!r}")
        where = body_value(scene, name)
        if where is None and name not in scene.parameters:
            known = ", ".join(sorted(scene.parameters)) or "none"
            raise SceneError(f"--set {name}: not a parameter of scene {scene.name} (its parameters: {known}; "
                             "a body value is bodies[i].<source>.<key> or <body name>.<key>)")
        canon = name if where is None else f"bodies[{where[0]}].{where[1]}.{where[2]}"
        if canon in seen:
            raise SceneError(f"--set {name}: given twice" + (f" (as {seen[canon]})" if seen[canon] != name else ""))
        seen[canon] = name
        grid[name] = _values(name, vals)
        if where is not None:   # the key exists and takes a number: the first value, validated as the scene
            edited_scene(scene, {name: grid[name][0]})
    if not grid:
        raise SceneError("--set: give at least one parameter to sweep, NAME=v1,v2,...")
    return grid


def edited_scene(scene: Scene, values: dict) -> Scene:
    """``scene`` with body values changed ({body path: value}, :func:`body_value`), re-validated from its text."""
    import yaml

    from .scene import parse_scene
    from .scene_yaml import load_yaml
    if not values:
        return scene
    if not scene.text:
        raise SceneError("--set: sweeping a body value needs the scene's text (load the scene from a file)")
    data = load_yaml(scene.text)
    for name, v in values.items():
        i, kind, key = body_value(scene, name)
        data["bodies"][i][kind][key] = float(v)
    try:
        return parse_scene(yaml.safe_dump(data, sort_keys=False), scene.directory, scene.name)
    except SceneError as e:
        raise SceneError(f"--set {_fmt_point(values)}: {e}") from None


def _short(v) -> str:
    return f"{len(v)} entries" if isinstance(v, (list, tuple)) else str(v)


def _same_structure(base, prep, values: dict) -> None:
    """Refuse a point whose model is not the base build's, naming the part that changed."""
    if prep.digest == base.digest:
        return
    what = _fmt_point(values)
    for b0, b1 in zip(base.parts, prep.parts):
        k0, k1 = b0.structure.key(), b1.structure.key()
        diff = [f"{k}: {_short(k0.get(k))} -> {_short(k1.get(k))}" for k in sorted(set(k0) | set(k1))
                if k0.get(k) != k1.get(k)]
        if diff:
            raise SceneError(f"--set {what}: changes the structure of body {b0.spec.name} ({'; '.join(diff)}), "
                             "not only numbers; a sweep runs on one build, so run these values on their own")
    raise SceneError(f"--set {what}: changes the generated code, not only numbers (the build's content hash "
                     "differs); a sweep runs on one build, so run these values on their own")


def _integrate_point(job):
    """One point, in a worker: load the library, integrate, return (outputs, wall time)."""
    library, name, layout_dict, fd, x0, p, grid, opt = job
    from .model import Layout
    from .simulate import LoadedModel, integrate
    model = LoadedModel(library, name, Layout.from_dict(layout_dict), finite_differences=fd)
    res = integrate(model, np.asarray(x0), np.asarray(p), np.asarray(grid), opt)
    return res.y, float(res.stats.get("wall_time_s", math.nan))


def _pick_scheduler(scheduler: str, workers: int) -> str:
    if scheduler not in SCHEDULERS:
        raise ValueError(f"--scheduler: must be one of {', '.join(SCHEDULERS)}, got {scheduler!r}")
    if workers <= 1 and scheduler == "auto":
        return "serial"
    if scheduler == "dask":
        import importlib.util
        if importlib.util.find_spec("dask") is None:
            raise ValueError("--scheduler dask: Dask is not installed (pip install dask, or "
                             "pip install -e '.[sweep]')")
        return "dask"
    return "processes" if scheduler == "auto" else scheduler


def sweep_scene(scene: Scene, grid: dict, workers: int | None = None, scheduler: str = "auto",
                cache: Path | None = None, progress=None) -> SweepResult:
    """Run the scene at every point of ``grid`` ({parameter or body value: values}, :func:`parse_settings`)
    on one build."""
    from .pipeline import build, parameter_vector, prepare
    from .run import consistent_x0, load_model
    from .simulate import Options
    say = progress or (lambda msg: None)
    workers = max(1, int(workers if workers is not None else (os.cpu_count() or 1)))
    names = tuple(grid)
    points = [dict(zip(names, combo)) for combo in itertools.product(*(grid[n] for n in names))]
    prep = prepare(scene)
    body_names = [n for n in names if body_value(scene, n) is not None]
    preps = []     # per point: the edited scene's body stage (new invariants), refused if not the same build
    for pt in points:
        if body_names:
            bv = {n: pt[n] for n in body_names}
            preps.append(prepare(edited_scene(scene, bv)))
            _same_structure(prep, preps[-1], bv)
        else:
            preps.append(prep)
    b = build(prep, cache, progress)
    model = load_model(b)
    lay = model.layout
    p0 = parameter_vector(prep, lay)
    idx = {n: lay.params.parameter(n) for n in names if n not in body_names}   # typed entries: parameter n
    sim = scene.simulation
    opt = Options(sim.integrator, sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps)
    t = np.linspace(0.0, sim.t_end, sim.n_output)
    jobs = []
    for pt, pprep in zip(points, preps):
        p = parameter_vector(pprep, lay) if pprep is not prep else p0.copy()
        for n, i in idx.items():
            p[i] = pt[n]
        x0 = consistent_x0(pprep, model, p)
        jobs.append((str(b.library), b.manifest.name, b.manifest.layout.to_dict(), model.finite_differences, x0, p, t, opt))
    used = _pick_scheduler(scheduler, workers if len(jobs) > 1 else 1)
    say(f"sweep: {len(jobs)} points over {', '.join(names)} on one build ({used}, {workers} workers)")
    tic = time.perf_counter()
    if used == "serial":
        out = []
        for k, job in enumerate(jobs):
            out.append(_integrate_point(job))
            count(progress, "sweep", k + 1, len(jobs), _fmt_point(points[k]))
    elif used == "dask":
        import dask
        tasks = [dask.delayed(_integrate_point)(j) for j in jobs]
        try:   # a running dask.distributed client (a cluster) takes the points
            from distributed import get_client
            get_client()
            out = list(dask.compute(*tasks))
        except (ImportError, ValueError):
            out = list(dask.compute(*tasks, scheduler="processes", num_workers=workers))
        count(progress, "sweep", len(jobs), len(jobs))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        out = [None] * len(jobs)
        with ProcessPoolExecutor(max_workers=workers) as ex:
            futs = {ex.submit(_integrate_point, j): k for k, j in enumerate(jobs)}
            for done, f in enumerate(as_completed(futs), 1):
                out[futs[f]] = f.result()
                count(progress, "sweep", done, len(jobs), _fmt_point(points[futs[f]]))
    say(f"sweep: {time.perf_counter() - tic:.2f} s in all")
    y = np.stack([o[0] for o in out]) if out else np.zeros((0, len(t), len(lay.y)))
    return SweepResult(names, points, t, y, tuple(lay.y), [o[1] for o in out], used, b.reused)


def _fmt_point(pt: dict) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in pt.items())


def sweep_table(r: SweepResult, max_outputs: int = 4) -> str:
    """A short table for the terminal: the swept values, the final value of the first ``max_outputs``
    outputs and the integration time per point (sweep.csv has every output's final, min and max)."""
    outs = r.outputs[:max_outputs]
    head = [*r.names, *(f"{o}(end)" for o in outs), "integration [s]"]
    rows = [[f"{pt[n]:.6g}" for n in r.names] + [f"{r.y[k, -1, j]:.6g}" for j in range(len(outs))]
            + [f"{r.wall_s[k]:.3g}"] for k, pt in enumerate(r.points)]
    width = [max(len(h), *(len(row[c]) for row in rows)) if rows else len(h) for c, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, width))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(row, width)) for row in rows]
    if len(r.outputs) > len(outs):
        lines.append(f"({len(r.outputs) - len(outs)} more outputs in sweep.csv)")
    return "\n".join(lines) + "\n"


def sweep_csv(r: SweepResult) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*r.names, *(f"{o}_{s}" for o in r.outputs for s in ("final", "min", "max")), "integration_s"])
    for k, pt in enumerate(r.points):
        vals = []
        for j in range(len(r.outputs)):
            col = r.y[k, :, j]
            vals += [repr(float(col[-1])), repr(float(col.min())), repr(float(col.max()))]
        w.writerow([repr(float(pt[n])) for n in r.names] + vals + [repr(r.wall_s[k])])
    return buf.getvalue()


def write_sweep(r: SweepResult, out: Path, title: str = "") -> dict:
    """sweep.csv, sweep.npz and sweep.png in ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"csv": out / "sweep.csv", "npz": out / "sweep.npz", "png": out / "sweep.png"}
    write_atomic(files["csv"], sweep_csv(r))
    buf = io.BytesIO()
    np.savez(buf, t=r.t, y=r.y, outputs=np.array(r.outputs), names=np.array(r.names),
             points=np.array([[pt[n] for n in r.names] for pt in r.points], dtype=float))
    write_atomic(files["npz"], buf.getvalue())
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    ny = max(len(r.outputs), 1)
    fig = Figure(figsize=(7, 1.8 * ny + 0.8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(ny, 1, sharex=True, squeeze=False)
    for j, nm in enumerate(r.outputs):
        ax = axes[j, 0]
        for k, pt in enumerate(r.points):
            ax.plot(r.t, r.y[k, :, j], lw=0.9, color=f"C{k % 10}", label=_fmt_point(pt) if j == 0 else None)
        ax.set_ylabel(nm, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    if len(r.points) <= 12:
        axes[0, 0].legend(fontsize=7, ncol=2)
    fig.suptitle(title or f"sweep over {', '.join(r.names)}")
    fig.tight_layout()
    tmp = files["png"].with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    tmp.replace(files["png"])
    return files
