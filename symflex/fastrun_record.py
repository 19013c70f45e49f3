"""The run record a successful ``symflex run`` leaves for the next run of the same scene file
(:mod:`symflex.fastrun`, which reads it without numpy or CasADi's Python module).

A record is written only for what the warm path reproduces exactly: a model with states and
no inputs, integrated by ``rk`` (the library's C loop) or ``idas``, ``cvodes``, ``adams``
(the normal path's integrator, serialized), with dense outputs, and a run without range
warnings. Anything else keeps the normal path, with a reason logged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import tempfile
from pathlib import Path, PurePath

import numpy as np

from .fastrun import FORMAT, _sha256_file, record_path, run_key
from .atomic import write_atomic

log = logging.getLogger(__name__)


class NotRecordable(Exception):
    """The run is not one the warm path reproduces (the message says why)."""


def scene_files(scene, directory: Path) -> dict:
    """The files a scene names (paths in its parsed tree, or strings naming a file under its
    directory): absolute path -> SHA-256."""
    found, seen = {}, set()

    def walk(v):
        if id(v) in seen:
            return
        seen.add(id(v))
        if isinstance(v, PurePath):
            cands = [Path(v)]
        elif isinstance(v, str) and 0 < len(v) < 4096 and "\n" not in v:
            cands = [Path(v), directory / v]
        elif isinstance(v, dict):
            for k, w in v.items():
                walk(k), walk(w)
            return
        elif isinstance(v, (list, tuple, set, frozenset)):
            for w in v:
                walk(w)
            return
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            for f in dataclasses.fields(v):
                walk(getattr(v, f.name))
            return
        else:
            return
        for c in cands:
            try:
                if c.is_file():
                    found[str(c.resolve())] = _sha256_file(c)
            except (OSError, ValueError):
                pass
    walk(scene)
    return found


def range_bounds(prep, layout_x) -> list:
    """Per flexible body the data of :func:`symflex.fastrun._check_ranges`: its modal columns of x, each
    mode's largest displacement over the points :func:`symflex.ranges.deflections` measures, and the
    smallest deflection at which :func:`symflex.ranges.check_ranges` warns or fails."""
    from . import ranges as R
    out = []
    for _, pt, cols, L in R.measured_bodies(prep, layout_x):
        body = pt.body
        N = body.modes.shape[1]
        fields = [body.modes if N <= R._MAX_NODES else body.modes[:, np.linspace(0, N - 1, R._MAX_NODES).astype(int), :]]
        if body.points:
            fields.append(np.stack([p.modes for p in body.points.values()], axis=1))
        c = np.max([np.sqrt((F ** 2).sum(axis=2)).max(axis=1, initial=0.0) for F in fields], axis=0)
        limit = L                                          # longer than the body: impossible
        if pt.spec.source_type == "beam":
            limit = min(limit, R.FRACTION[R._order(pt)] * L)
            src = pt.spec.source
            A = src.get("A")
            Is = [src.get("Iz" if plane == "y" else "Iy") for plane in src.get("planes") or ("y", "z")]
            I = max((v for v in Is if v), default=math.nan)
            if A and math.isfinite(I) and A > 0:
                limit = min(limit, R.ELASTIC_STRAIN * L ** 2 / (1.5 * math.sqrt(12.0 * I / A)))
        out.append({"body": pt.spec.name, "columns": [int(k) for k in cols],
                    "max_mode_norm": [float(v) for v in c], "limit": float(limit)})
    return out


def _record(scene_path, key, r, effects_lines, progress_lines, casadi_file: Path) -> dict:
    """The record's content; raises :class:`NotRecordable`."""
    import casadi as ca

    from .pipeline import parameter_vector
    from .run import load_model, result_units
    from .simulate import Options, _c_driver, sundials_integrator
    from .units import label
    prep, res, b = r.prepared, r.result, r.build
    sim = prep.scene.simulation
    if r.summary.get("status") != "ok" or r.summary.get("warnings"):
        raise NotRecordable("the run has warnings")
    model = load_model(b)
    lay = model.layout
    if model.n_inputs or not lay.x:
        raise NotRecordable("a model with inputs or without states")
    options = Options(sim.integrator, sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps)
    p = parameter_vector(prep, lay)
    x0, t = np.asarray(res.x[0], dtype=float), np.asarray(res.t, dtype=float)
    rec = {"format": FORMAT, "key": key, "scene": prep.scene.name, "scene_path": str(Path(scene_path).resolve()),
           "name": model.name,
           "library": str(Path(b.library).resolve()), "library_size": Path(b.library).stat().st_size,
           "library_sha256": _sha256_file(b.library), "t": [float(v) for v in t], "t_end": float(sim.t_end),
           "x0": [float(v) for v in x0], "p": [float(v) for v in p], "x_names": list(lay.x), "y_names": list(lay.y),
           "options": dataclasses.asdict(options), "trajectory_sha256":
               hashlib.sha256(np.ascontiguousarray(res.x[1:], dtype=float).tobytes()).hexdigest()}
    if options.method == "rk":
        k = options.rk_steps
        dt = np.diff(t)
        if not np.allclose(dt, dt[0], rtol=1e-12, atol=0.0) or res.stats.get("nsteps") != k * (len(t) - 1):
            raise NotRecordable("rk on a non-uniform grid")
        if _c_driver(model.library, f"{model.name}_rk4_integrate") is None:
            raise NotRecordable("the library has no C integration loop")
        rec["rk"] = {"h": float(dt[0]) / k, "n": k * (len(t) - 1), "k": k}
    elif options.method in ("idas", "cvodes", "adams"):
        integ, args = sundials_integrator(model, x0, p, t, options, None)
        if set(args) - {"x0", "z0", "p"}:
            raise NotRecordable("an integrator with other arguments")
        fd, tmp = tempfile.mkstemp(dir=casadi_file.parent, prefix=f".{casadi_file.name}.{os.getpid()}.", suffix=".tmp")
        os.close(fd)
        try:
            integ.save(tmp)
            os.replace(tmp, casadi_file)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        rec.update(integrator_file=str(casadi_file), integrator_sha256=_sha256_file(casadi_file),
                   integrator_in=[integ.name_in(i) for i in range(integ.n_in())],
                   integrator_out=[integ.name_out(i) for i in range(integ.n_out())],
                   casadi_library=str(Path(ca.__file__).parent / "libcasadi.so"),
                   stats={k: v for k, v in res.stats.items() if k != "wall_time_s"})
        if "z0" in args:
            rec["z0"] = [float(v) for v in np.asarray(args["z0"], dtype=float).ravel()]
    elif options.method == "idas_c":         # the generated C driver, built beside the library by the run
        from .idas_c import driver_library
        drv = driver_library(model.library, model.name)
        rec.update(idas_c={"driver": str(drv.resolve()), "driver_sha256": _sha256_file(drv)},
                   stats={k: v for k, v in res.stats.items() if k != "wall_time_s"})
    else:
        raise NotRecordable(f"integrator {options.method}")
    f = model.function("outputs") if lay.y else None
    if f is not None:
        names = [f.name_in(i) for i in range(f.n_in())]
        sizes = {"t": 1, "x": len(lay.x), "p": len(p), "u": 0}
        if set(names) - set(sizes) or any(f.nnz_in(i) != sizes[nm] or not f.sparsity_in(i).is_dense()
                                          for i, nm in enumerate(names)) or \
                not f.sparsity_out(0).is_dense() or f.nnz_out(0) != len(lay.y):
            raise NotRecordable("outputs with other inputs or sparse ones")
        rec["outputs_in"] = names
    units = result_units(prep, lay.y)
    summary = {k: v for k, v in r.summary.items() if k not in ("outputs", "integrator", "timings_s", "warnings", "status")}
    summary["build"] = dict(summary["build"], reused=True)           # as a warm run says
    rec.update(units=units, csv_header=[label("t", "s"), *(label(nm, u) for nm, u in zip(lay.y, units))],
               summary=json.loads(json.dumps(summary)), effects_lines=list(effects_lines),
               progress=list(progress_lines), ranges=range_bounds(prep, lay.x),
               files=scene_files(prep.scene, Path(scene_path).resolve().parent))
    return rec


def _prune(path: Path, scene_path: str) -> None:
    """Remove the older records of the same scene file (other keys: code or versions since changed)."""
    stem = path.name[:-len(path.name.rsplit("-", 1)[1])]
    for old in path.parent.glob(f"{stem}*.json"):
        if old == path:
            continue
        try:
            if json.loads(old.read_text(encoding="utf-8")).get("scene_path") != scene_path:
                continue
            old.unlink()
            old.with_suffix(".casadi").unlink(missing_ok=True)
        except (OSError, ValueError):
            continue
        log.info("removed the older run record %s", old)


def scene_line(scene) -> str:
    """The first progress line of ``symflex run``."""
    return f"scene {scene.name}: {len(scene.bodies)} bod{'y' if len(scene.bodies) == 1 else 'ies'}"


def warm_progress(r) -> list:
    """The progress lines of a warm run of ``r``'s scene before its integration."""
    from .pipeline import describe_bodies
    return [scene_line(r.prepared.scene), *describe_bodies(r.prepared), f"reusing build {r.build.directory}"]


def write_record(scene_path, cache, r, effects_lines=(), key: str | None = None) -> Path | None:
    """Keep the run record of a successful run ``r`` (:class:`symflex.run.RunResult`) of the scene file
    ``scene_path`` in ``cache``; returns its path, or None (not recordable, or not writable: logged).

    Parameters
    ----------
    scene_path : path
        The scene file the run read.
    cache : path or None
        The build cache (None: the default).
    r : RunResult
        The run, as ``symflex run`` made it.
    effects_lines : sequence of str
        What ``symflex run`` printed about the effects.
    key : str, optional
        :func:`symflex.fastrun.run_key` of ``scene_path`` taken before the run (default: now).
    """
    try:
        key = key or run_key(scene_path)
        path = record_path(cache, scene_path, key)
        path.parent.mkdir(parents=True, exist_ok=True)
        rec = _record(scene_path, key, r, effects_lines, warm_progress(r), path.with_suffix(".casadi"))
        write_atomic(path, json.dumps(rec, indent=1, sort_keys=True) + "\n")
        _prune(path, rec["scene_path"])
    except NotRecordable as e:
        log.info("no run record for %s: %s", scene_path, e)
        return None
    except (OSError, RuntimeError, ValueError) as e:
        log.warning("no run record for %s (%s: %s)", scene_path, type(e).__name__, e)
        return None
    log.info("run record %s written", path)
    return path
