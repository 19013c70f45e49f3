"""A warm ``symflex run`` without numpy, CasADi's Python module, sympy or YAML: the run record.

A run that finds its compiled model in the build cache spends most of its time importing
(numpy and CasADi alone take longer than parsing the scene, loading the body stage, the
integration and writing the results together). Everything such a run computes before the
integration is a function of the scene file, the files it names and the code: the parameter
vector p, the consistent initial state, the output grid, the library, the summary's
description of the bodies. After a successful run, :func:`symflex.fastrun_record.write_record`
keeps these in a *run record*, ``<build cache>/runs/<scene>-<key>.json``; the next run of the
same scene file reads it and drives the compiled C directly through ctypes:

* ``integrator: rk``: the library's own loop ``<name>_rk4_integrate`` (the call the normal
  path makes);
* ``idas_c``: the generated C IDAS driver the normal run built beside the library (its hash is
  recorded), through symflex.idas_c's ctypes bindings;
* ``idas``, ``cvodes``, ``adams``: the very integrator the normal path builds
  (:func:`symflex.simulate.sundials_integrator`), serialized next to the record
  (``<record>.casadi``) and evaluated through CasADi's C API (``casadi_c_*`` in libcasadi),
  the same library code with the same options;
* the outputs: the library's ``<name>_outputs`` once per output time (what CasADi's mapped
  evaluation calls);
* the range check (symflex.ranges): a bound, the sum over modes of ``|eta_k| max_p |phi_k(p)|``,
  kept below the smallest deflection that could warn (recorded per body); a run that comes
  closer takes the normal path, which measures the deflections themselves.

The results are those of the normal path, bit for bit: the record holds the SHA-256 of the
normal run's trajectory, and a warm run whose trajectory differs (or whose integration fails,
or whose outputs are not finite) is discarded and run again on the normal path, as is every
run the record cannot serve (no record, another key, a file that changed, a library that does
not verify). The key (:func:`run_key`) covers the scene file's path and bytes, the working
directory, every module of the package and every template (not only the code-shaping ones of
:func:`symflex.cache.code_digest`: this path skips run.py and simulate.py too), the Python
version and the installed numpy, scipy and CasADi. ``SYMFLEX_FAST_RUN=0`` turns the path off.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import logging
import math
import os
import sys
import time
from pathlib import Path
from typing import NamedTuple

log = logging.getLogger(__name__)

FORMAT = 1
RUNS_DIR = "runs"
DISTS = ("numpy", "scipy", "casadi")


class Fallback(Exception):
    """The run record cannot serve this run (the message says why): the normal path runs it."""


class FastRun(NamedTuple):
    """What ``symflex run`` prints of a run served by its record."""

    scene_name: str
    summary: dict
    files: dict
    stats: dict
    effects_lines: list


# ----------------------------------------------------------------------------- the key
def _sha256_file(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _signature(root: str, suffix: str, rel: str = "") -> list:
    """(relative path, size, modification time in ns) of every ``*suffix`` file under ``root``, sorted."""
    out = []
    try:
        entries = list(os.scandir(root))
    except OSError:
        return out
    for e in entries:
        if e.name.startswith(".") or e.name == "__pycache__":
            continue
        name = f"{rel}{e.name}"
        if e.is_dir():
            out += _signature(e.path, suffix, f"{name}/")
        elif e.name.endswith(suffix):
            st = e.stat()
            out.append((name, st.st_size, st.st_mtime_ns))
    return sorted(out)


def package_signature() -> list:
    """Every module of the package and every template by path, size and modification time (the test
    Python itself applies to its cached bytecode): a change to any of them changes the run key."""
    here = os.path.dirname(os.path.abspath(__file__))
    templates = next((d for d in (os.path.join(here, "templates"), os.path.join(os.path.dirname(here), "templates"))
                      if os.path.isdir(d)), "")          # as symflex.resources.templates_dir
    return [here, _signature(here, ".py"), templates, _signature(templates, ".j2")]


def installed_versions() -> dict:
    """The installed distributions of :data:`DISTS` by their ``*.dist-info`` names, found without
    importing them (the first ``sys.path`` entry holding the package, as the import system looks)."""
    out = {}
    for dist in DISTS:
        site = next((d for d in sys.path if d and os.path.isfile(os.path.join(d, dist, "__init__.py"))), None)
        try:
            out[dist] = "absent" if site is None else \
                sorted(n for n in os.listdir(site) if n.startswith(f"{dist}-") and n.endswith(".dist-info"))
        except OSError:
            out[dist] = "unknown"
    return out


def run_key(scene_path) -> str:
    """The key of a run of the scene file ``scene_path`` (see the module's description)."""
    scene = Path(scene_path).resolve()
    key = {"format": FORMAT, "scene": str(scene), "scene_sha256": _sha256_file(scene), "cwd": os.getcwd(),
           "package": package_signature(), "python": sys.version, "platform": sys.platform,
           "dists": installed_versions()}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def record_path(cache, scene_path, key: str) -> Path:
    """Where the run record of ``key`` lives in the build cache ``cache`` (None: the default)."""
    from .cache import cache_root
    stem = "".join(c if c.isalnum() or c in "_.-" else "_" for c in Path(scene_path).stem)[:48]
    return (Path(cache) if cache else cache_root()) / RUNS_DIR / f"{stem}-{key[:32]}.json"


# ----------------------------------------------------------------------------- the warm run
def fast_run(scene_path, out=None, cache=None, plot: bool = True, progress=None,
             key: str | None = None) -> FastRun | None:
    """Run the scene file ``scene_path`` from its run record, or return None (the reason logged) for
    the normal path to run it.

    Parameters
    ----------
    scene_path : path
        The scene file.
    out : path, optional
        The output directory (default ``out/<scene name>``).
    cache : path, optional
        The build cache (default :func:`symflex.cache.cache_root`).
    plot : bool
        Also write ``outputs.png`` (this imports numpy and matplotlib).
    progress : callable, optional
        Receives the progress lines of the normal path.
    key : str, optional
        :func:`run_key` of ``scene_path``, if the caller has it.

    Returns
    -------
    FastRun or None
    """
    if os.environ.get("SYMFLEX_FAST_RUN", "1") == "0":
        return None
    tic = time.perf_counter()
    say = progress or (lambda msg: None)
    try:
        rec = load_record(scene_path, cache, key)
        sim = simulate_record(rec)
        return _finish(rec, sim, tic, Path(out) if out else Path("out", rec["scene"]), plot, say)
    except Fallback as e:
        log.info("run record of %s: %s: the normal path runs it", scene_path, e)
    except (KeyError, TypeError, AttributeError, ValueError, OSError) as e:    # a record of another shape
        log.warning("run record of %s: unusable (%s: %s): the normal path runs it", scene_path, type(e).__name__, e)
    return None


def load_record(scene_path, cache, key: str | None = None) -> dict:
    """The verified run record of ``scene_path`` (``key``: its :func:`run_key`); raises :class:`Fallback`."""
    try:
        key = key or run_key(scene_path)
        path = record_path(cache, scene_path, key)
        rec = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise Fallback("no run record") from None
    except (OSError, ValueError) as e:
        raise Fallback(f"unreadable ({type(e).__name__}: {e})") from None
    if rec.get("format") != FORMAT or rec.get("key") != key:
        raise Fallback("a record of another key or format")
    for f, digest in rec["files"].items():          # the files the scene names
        try:
            ok = _sha256_file(f) == digest
        except OSError:
            ok = False
        if not ok:
            raise Fallback(f"{f} changed")
    lib = Path(rec["library"])
    try:
        ok = lib.stat().st_size == rec["library_size"] and _sha256_file(lib) == rec["library_sha256"]
    except OSError:
        ok = False
    if not ok:
        raise Fallback(f"the library {lib} is missing or not the one recorded")
    if rec.get("integrator_file"):
        try:
            ok = _sha256_file(rec["integrator_file"]) == rec["integrator_sha256"]
        except OSError:
            ok = False
        if not ok:
            raise Fallback("the serialized integrator is missing or changed")
    if rec.get("idas_c"):
        try:
            ok = _sha256_file(rec["idas_c"]["driver"]) == rec["idas_c"]["driver_sha256"]
        except OSError:
            ok = False
        if not ok:
            raise Fallback("the IDAS driver library is missing or changed")
    rec["_path"] = str(path)
    return rec


def _c_int(lib, name: str):
    """The ctypes type of the library's ``casadi_int``."""
    size = getattr(lib, f"{name}_casadi_int_size")()
    return {4: ctypes.c_int, 8: ctypes.c_longlong}[size]


def simulate_record(rec: dict) -> dict:
    """Integrate and evaluate the outputs as the record says: ``t``, ``x`` and ``y`` as lists of rows,
    ``stats``; raises :class:`Fallback` (a failed integration or check: the normal path reports it)."""
    dbl, dp = ctypes.c_double, ctypes.POINTER(ctypes.c_double)
    try:
        lib = ctypes.CDLL(rec["library"])
    except OSError as e:
        raise Fallback(f"cannot load the library ({e})") from None
    name, t, x0, p = rec["name"], rec["t"], rec["x0"], rec["p"]
    nx, nt = len(x0), len(t)
    X0, P, xf = (dbl * nx)(*x0), (dbl * len(p))(*p), (dbl * (nx * (nt - 1)))()
    method = rec["options"]["method"]
    tic = time.perf_counter()
    if method == "rk":
        fn = getattr(lib, f"{name}_rk4_integrate")
        fn.argtypes = [dp, dbl, dbl, ctypes.c_long, ctypes.c_long, dp, dp]
        fn.restype = ctypes.c_int
        rk = rec["rk"]
        tic = time.perf_counter()
        flag = fn(X0, t[0], rk["h"], rk["n"], rk["k"], P, xf)
        wall = time.perf_counter() - tic
        if flag:
            raise Fallback(f"the compiled step returned {flag}")
        stats = {"method": "rk", "nsteps": rk["n"], "nfevals": 4 * rk["n"], "success": True}
    elif method == "idas_c":
        wall = _idas_c(rec, X0, P, xf)
        stats = dict(rec["stats"])
    else:
        wall = _sundials(rec, X0, P, xf)
        stats = dict(rec["stats"])
    if hashlib.sha256(bytes(xf)).hexdigest() != rec["trajectory_sha256"]:
        raise Fallback("the trajectory differs from the recorded run's")
    stats["wall_time_s"] = wall
    flat = list(xf)
    xs = [list(x0)] + [flat[i * nx:(i + 1) * nx] for i in range(nt - 1)]
    if not all(math.isfinite(v) and abs(v) <= 1e100 for row in xs for v in row):
        raise Fallback("the state became infinite or NaN")
    y = _outputs(lib, rec, xs, P)
    _check_ranges(rec, xs)
    return {"t": t, "x": xs, "y": y, "stats": stats}


def _sundials(rec: dict, X0, P, xf) -> float:
    """The recorded CasADi integrator through CasADi's C API (libcasadi); the wall time of its call."""
    dbl, dp = ctypes.c_double, ctypes.POINTER(ctypes.c_double)
    try:
        ca = ctypes.CDLL(rec["casadi_library"])
    except OSError as e:
        raise Fallback(f"cannot load CasADi's library ({e})") from None
    ci = ctypes.c_longlong
    if ca.casadi_c_int_width() != ctypes.sizeof(ci) or ca.casadi_c_real_width() != 8:
        raise Fallback("CasADi's C API has other integer or real widths")
    if ca.casadi_c_push_file(rec["integrator_file"].encode()) != 0:
        raise Fallback("CasADi could not read the serialized integrator")
    try:
        fid = ca.casadi_c_id(b"sim")
        if fid < 0:
            raise Fallback("the serialized file holds no integrator 'sim'")
        ca.casadi_c_n_in_id.restype = ca.casadi_c_n_out_id.restype = ci
        n_in, n_out = ca.casadi_c_n_in_id(fid), ca.casadi_c_n_out_id(fid)
        sz = [ci() for _ in range(4)]
        ca.casadi_c_work_id(fid, *[ctypes.byref(v) for v in sz])
        sz_arg, sz_res, sz_iw, sz_w = (max(1, v.value) for v in sz)
        arg, res = (dp * max(sz_arg, n_in))(), (dp * max(sz_res, n_out))()
        bufs = {"x0": X0, "p": P}
        if "z0" in rec:
            bufs["z0"] = (dbl * len(rec["z0"]))(*rec["z0"])
        for i, nm in enumerate(rec["integrator_in"]):
            if nm in bufs:
                arg[i] = ctypes.cast(bufs[nm], dp)
        res[rec["integrator_out"].index("xf")] = ctypes.cast(xf, dp)
        iw, w = (ci * sz_iw)(), (dbl * sz_w)()
        mem = ca.casadi_c_checkout_id(fid)
        tic = time.perf_counter()
        flag = ca.casadi_c_eval_id(fid, arg, res, iw, w, mem)
        wall = time.perf_counter() - tic
        ca.casadi_c_release_id(fid, mem)
    finally:
        ca.casadi_c_pop()
    if flag:
        raise Fallback(f"the integrator returned {flag}")
    return wall


def _idas_c(rec: dict, X0, P, xf) -> float:
    """The generated C IDAS driver the record names (``simulation.integrator: idas_c``), through
    symflex.idas_c's bindings; the wall time of its run."""
    from .idas_c import DriverError, bind, drive
    try:
        fns = bind(ctypes.CDLL(rec["idas_c"]["driver"]), rec["name"])
    except (OSError, AttributeError) as e:
        raise Fallback(f"cannot load the IDAS driver ({e})") from None
    o, t = rec["options"], rec["t"]
    try:
        return drive(fns, o["rtol"], o["atol"], o["max_num_steps"], t[0], X0, P,
                     (ctypes.c_double * (len(t) - 1))(*t[1:]), len(t) - 1, None, xf)[0]
    except DriverError as e:
        raise Fallback(str(e)) from None


def _outputs(lib, rec: dict, xs: list, P) -> list:
    """The outputs at each output time: the library's ``<name>_outputs``, one call per time."""
    name, ny = rec["name"], len(rec["y_names"])
    if not ny:
        return [[] for _ in xs]
    dbl, dp = ctypes.c_double, ctypes.POINTER(ctypes.c_double)
    ci = _c_int(lib, name)
    f = getattr(lib, f"{name}_outputs")
    sz = [ci() for _ in range(4)]
    getattr(lib, f"{name}_outputs_work")(*[ctypes.byref(v) for v in sz])
    sz_arg, sz_res, sz_iw, sz_w = (max(1, v.value) for v in sz)
    names = rec["outputs_in"]
    arg, res = (dp * max(sz_arg, len(names)))(), (dp * sz_res)()
    T, X, Y = dbl(), (dbl * len(xs[0]))(), (dbl * ny)()
    arg[names.index("t")], arg[names.index("x")] = ctypes.cast(ctypes.pointer(T), dp), ctypes.cast(X, dp)
    arg[names.index("p")] = ctypes.cast(P, dp)
    res[0] = ctypes.cast(Y, dp)
    iw, w = (ci * sz_iw)(), (dbl * sz_w)()
    mem = getattr(lib, f"{name}_outputs_checkout")()
    y = []
    try:
        for tk, xk in zip(rec["t"], xs):
            T.value = tk
            X[:] = xk
            if f(arg, res, iw, w, mem):
                raise Fallback("the outputs function failed")
            row = list(Y)
            if not all(math.isfinite(v) for v in row):
                raise Fallback("an output is not finite")
            y.append(row)
    finally:
        getattr(lib, f"{name}_outputs_release")(mem)
    return y


def _check_ranges(rec: dict, xs: list) -> None:
    """Raise :class:`Fallback` unless every body's deflection bound stays below its first warning."""
    for b in rec["ranges"]:
        cols, c, limit = b["columns"], b["max_mode_norm"], b["limit"]
        worst = max(sum(abs(row[j]) * ck for j, ck in zip(cols, c)) for row in xs)
        if not worst * (1.0 + 1e-9) < limit:
            raise Fallback(f"body {b['body']}: the deflection bound {worst:.4g} m reaches {limit:.4g} m, "
                           "where the range check may warn")


# ----------------------------------------------------------------------------- results
def _finish(rec, sim, tic, out: Path, plot: bool, say) -> FastRun:
    for line in rec["progress"]:
        say(line)
    say(f"reusing run record {rec['_path']} (SYMFLEX_FAST_RUN=0: the normal path)")
    o = rec["options"]
    t, y, stats = sim["t"], sim["y"], sim["stats"]
    say(f"integrating 0 .. {rec['t_end']:g} s with {o['method']} ({len(t)} output times)")
    say(f"integrated t = {float(t[-1]):g} s of {rec['t_end']:g} s in {stats.get('wall_time_s', 0.0):.3g} s")
    summary = dict(rec["summary"], status="ok", warnings=[], integrator=stats)
    summary["timings_s"] = {"prepare_s": _before(tic, sim), "prepare_bodies_s": 0.0,
                            "integrate_s": stats["wall_time_s"]}
    summary["outputs"] = {nm: {"final": float(y[-1][i]), "min": float(min(r[i] for r in y)),
                               "max": float(max(r[i] for r in y)), "unit": unit}
                          for i, (nm, unit) in enumerate(zip(rec["y_names"], rec["units"]))}
    from .fastrun_output import results_csv
    from .fastrun_output import stage as output_stage
    stage = output_stage(Path(out))
    try:
        stage.write("results.csv", results_csv(rec["csv_header"], t, y))
        if plot:
            _plot(rec, sim, stage.path("outputs.png"))
        summary["timings_s"]["total_s"] = time.perf_counter() - tic
        stage.write("summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
        done = stage.publish()
    finally:
        stage.discard()
    files = {key: done[name] for key, name in (("csv", "results.csv"), ("png", "outputs.png"),
                                               ("summary", "summary.json")) if name in done}
    log.info("run record %s served the run", rec["_path"])
    return FastRun(rec["scene"], summary, files, stats, list(rec["effects_lines"]))


def _before(tic: float, sim: dict) -> float:
    """The time before the integration: the record's lookup, verification and loading."""
    return max(0.0, time.perf_counter() - tic - sim["stats"]["wall_time_s"])


def _plot(rec, sim, path) -> None:
    """outputs.png by symflex.run.plot_outputs (imports numpy, matplotlib and the normal path)."""
    from types import SimpleNamespace

    import numpy as np

    from .run import plot_outputs
    from .simulate import SimulationResult
    lay = SimpleNamespace(x=tuple(rec["x_names"]), y=tuple(rec["y_names"]))
    res = SimulationResult(np.array(sim["t"]), np.array(sim["x"]), np.array(sim["y"]), lay, sim["stats"])
    plot_outputs(res, path, title=rec["scene"], units=rec["units"])
