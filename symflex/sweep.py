"""Parameter sweeps over one build (``symflex sweep``).

A scene's ``parameters`` are run-time entries of the parameter vector (``param.<name>``), so a
sweep over them never rebuilds: the scene is prepared and built once, and every point of the
grid (the Cartesian product of the values given per parameter) is one integration of the same
library with its own p and its own consistent initial state. The points run in parallel worker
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
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .codegen import write_atomic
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


def parse_settings(scene: Scene, settings) -> dict:
    """``["Os=2,3,4", ...]`` -> {"Os": [2.0, 3.0, 4.0], ...}; every name must be a scene parameter."""
    grid = {}
    for item in settings:
        name, sep, vals = str(item).partition("=")
        name = name.strip()
        if not sep or not name:
            raise SceneError(f"--set: expected NAME=v1,v2,..., got {item!r}")
        if name not in scene.parameters:
            known = ", ".join(sorted(scene.parameters)) or "none"
            raise SceneError(f"--set {name}: not a parameter of scene {scene.name} (its parameters: {known})")
        values = []
        for v in vals.split(","):
            try:
                x = float(v)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise SceneError(f"--set {name}: values must be finite numbers, got {v.strip()!r}")
            values.append(x)
        if name in grid:
            raise SceneError(f"--set {name}: given twice")
        grid[name] = values
    if not grid:
        raise SceneError("--set: give at least one parameter to sweep, NAME=v1,v2,...")
    return grid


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
    """Run the scene at every point of ``grid`` ({parameter: values}) on one build."""
    from .pipeline import build, parameter_vector, prepare
    from .run import consistent_x0, load_model
    from .simulate import Options
    say = progress or (lambda msg: None)
    workers = max(1, int(workers if workers is not None else (os.cpu_count() or 1)))
    names = tuple(grid)
    points = [dict(zip(names, combo)) for combo in itertools.product(*(grid[n] for n in names))]
    prep = prepare(scene)
    b = build(prep, cache, progress)
    model = load_model(b)
    lay = model.layout
    p0 = parameter_vector(prep, lay)
    idx = {n: lay.params.parameter(n) for n in names}   # typed entries: the scene parameter n
    sim = scene.simulation
    opt = Options(sim.integrator, sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps)
    t = np.linspace(0.0, sim.t_end, sim.n_output)
    jobs = []
    for pt in points:
        p = p0.copy()
        for n, v in pt.items():
            p[idx[n]] = v
        x0 = consistent_x0(prep, model, p)
        jobs.append((str(b.library), b.manifest.name, b.manifest.layout.to_dict(), model.finite_differences, x0, p, t, opt))
    used = _pick_scheduler(scheduler, workers if len(jobs) > 1 else 1)
    say(f"sweep: {len(jobs)} points over {', '.join(names)} on one build ({used}, {workers} workers)")
    tic = time.perf_counter()
    if used == "serial":
        out = []
        for k, job in enumerate(jobs):
            out.append(_integrate_point(job))
            say(f"sweep: {k + 1}/{len(jobs)} done ({_fmt_point(points[k])})")
    elif used == "dask":
        import dask
        tasks = [dask.delayed(_integrate_point)(j) for j in jobs]
        try:   # a running dask.distributed client (a cluster) takes the points
            from distributed import get_client
            get_client()
            out = list(dask.compute(*tasks))
        except (ImportError, ValueError):
            out = list(dask.compute(*tasks, scheduler="processes", num_workers=workers))
        say(f"sweep: {len(jobs)}/{len(jobs)} done")
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        out = [None] * len(jobs)
        with ProcessPoolExecutor(max_workers=workers) as ex:
            futs = {ex.submit(_integrate_point, j): k for k, j in enumerate(jobs)}
            for done, f in enumerate(as_completed(futs), 1):
                out[futs[f]] = f.result()
                say(f"sweep: {done}/{len(jobs)} done ({_fmt_point(points[futs[f]])})")
    say(f"sweep: {time.perf_counter() - tic:.2f} s in all")
    y = np.stack([o[0] for o in out]) if out else np.zeros((0, len(t), len(lay.y)))
    return SweepResult(names, points, t, y, tuple(lay.y), [o[1] for o in out], used, b.reused)


def _fmt_point(pt: dict) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in pt.items())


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
