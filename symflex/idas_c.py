"""``simulation.integrator: idas_c``: the generated C IDAS driver (``<name>_idas.c``, docs/embedding.md)
run by ``symflex run``.

The driver is built once per library, next to it (``lib<name>_idas.so``, linked against the model's
library and SUNDIALS; written to a temporary file and renamed), and called through ctypes: one call
(``<name>_idas_run``) integrates through every output time, so no Python runs while IDAS steps. It needs
the analytic Jacobian (a scene with ``idas_c`` resolves ``build.jacobian: auto`` to ``symbolic``) and
SUNDIALS's headers and libraries (Debian: ``libsundials-dev``). A warm run (symflex.fastrun) calls the
same library through :func:`bind` with no numpy or CasADi.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

LIBS = ["-lsundials_idas", "-lsundials_nvecserial", "-lsundials_sunmatrixdense", "-lm"]


class DriverError(RuntimeError):
    """The driver cannot be built or refuses the model (the message says what to change)."""


class Stats(ctypes.Structure):
    """``<name>_idas_stats_t``."""

    _fields_ = [(nm, ctypes.c_long) for nm in ("steps", "residuals", "jacobians", "setups", "newton_iterations",
                                               "newton_failures", "error_test_failures")]


def driver_library(library: str | Path, name: str) -> Path:
    """``lib<name>_idas.so`` beside ``library``, built from the ``<name>_idas.c`` there when missing or
    older than its sources."""
    library = Path(library).resolve()
    d = library.parent
    src = d / f"{name}_idas.c"
    if not src.exists():
        raise DriverError(f"simulation.integrator: idas_c needs the generated driver {src.name}, which this "
                          "build does not have (a model without states has nothing to integrate)")
    if f"#define {name.upper()}_IDAS_HAS_JACOBIAN 1" not in (d / f"{name}_idas.h").read_text():
        raise DriverError("simulation.integrator: idas_c needs the analytic Jacobian: set build: "
                          "{jacobian: symbolic} (or leave it auto)")
    out = d / f"lib{name}_idas.so"
    if out.exists() and out.stat().st_mtime >= max(src.stat().st_mtime, library.stat().st_mtime):
        return out
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise DriverError("simulation.integrator: idas_c needs a C compiler (gcc or cc, or $CC)")
    fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{out.name}.", suffix=".tmp")
    os.close(fd)
    try:
        proc = subprocess.run([cc, "-std=c99", "-O3", "-fPIC", "-shared", "-I", str(d), str(src), str(library),
                               "-o", tmp, *LIBS, f"-Wl,-rpath,{d}"], capture_output=True, text=True)
        if proc.returncode:
            missing = "idas/idas.h" in proc.stderr or "sundials_idas" in proc.stderr
            raise DriverError("simulation.integrator: idas_c could not build the driver" +
                              (": SUNDIALS's headers or libraries are missing (Debian/Ubuntu: apt-get install "
                               "libsundials-dev)" if missing else f":\n{proc.stderr[-2000:]}"))
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def bind(lib: ctypes.CDLL, name: str) -> dict:
    """The driver's calls (create, init, run, set_max_steps, stats, message, strerror, free) with their
    ctypes signatures."""
    dp, vp = ctypes.POINTER(ctypes.c_double), ctypes.c_void_p
    sig = {"create": ([ctypes.POINTER(vp), ctypes.c_double, ctypes.c_double, dp], ctypes.c_int),
           "init": ([vp, ctypes.c_double, dp, dp], ctypes.c_int),
           "run": ([vp, ctypes.c_long, dp, dp, dp], ctypes.c_int),
           "set_max_steps": ([vp, ctypes.c_long], ctypes.c_int),
           "stats": ([vp, ctypes.POINTER(Stats)], ctypes.c_int),
           "message": ([vp], ctypes.c_char_p),
           "strerror": ([ctypes.c_int], ctypes.c_char_p),
           "free": ([vp], None)}
    fns = {}
    for key, (args, res) in sig.items():
        f = getattr(lib, f"{name}_idas_{key}")
        f.argtypes, f.restype = args, res
        fns[key] = f
    return fns


def drive(fns: dict, rtol: float, atol: float, max_num_steps: int, t0: float, x0, p, t, n: int, u, x_out) -> tuple:
    """Create, integrate through the ``n`` times ``t`` (x(t[k]) into row k of ``x_out``) and free, with
    ctypes buffers (``p``, ``u`` may be None). Returns (wall time of init and run, :class:`Stats`); raises
    :class:`DriverError` with the driver's message."""
    s = ctypes.c_void_p()

    def check(code, what):
        if code:
            msg = fns["message"](s).decode() if s.value else ""
            raise DriverError(f"idas_c {what} failed: {msg or fns['strerror'](code).decode()}")
    check(fns["create"](ctypes.byref(s), rtol, atol, p), "create")
    try:
        check(fns["set_max_steps"](s, int(max_num_steps)), "set_max_steps")
        tic = time.perf_counter()
        check(fns["init"](s, float(t0), x0, u), "init")
        check(fns["run"](s, n, t, u, x_out), "run")
        wall = time.perf_counter() - tic
        st = Stats()
        fns["stats"](s, ctypes.byref(st))
    finally:
        fns["free"](s)
    return wall, st


def run(library: str | Path, name: str, x0, p, t_grid, rtol: float, atol: float, max_num_steps: int,
        U=None) -> tuple:
    """Integrate from ``x0`` at ``t_grid[0]`` through ``t_grid[1:]``; ``U``: inputs held per interval
    (rows), or None for their scene defaults. Returns (states (n_t, nx), IDAS's counters and the wall
    time of the call). Raises :class:`DriverError` with the driver's message."""
    import numpy as np      # here: the warm path (symflex.fastrun) uses this module without numpy
    fns = bind(ctypes.CDLL(str(driver_library(library, name))), name)   # it loads the model's library
    dp = ctypes.POINTER(ctypes.c_double)
    x0 = np.ascontiguousarray(x0, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    t = np.ascontiguousarray(t_grid[1:], dtype=float)
    out = np.zeros((len(t), len(x0)))
    uu = None if U is None else np.ascontiguousarray(U[:len(t)], dtype=float)
    wall, st = drive(fns, rtol, atol, max_num_steps, t_grid[0], x0.ctypes.data_as(dp),
                     p.ctypes.data_as(dp) if p.size else None, t.ctypes.data_as(dp), len(t),
                     None if uu is None else uu.ctypes.data_as(dp), out.ctypes.data_as(dp))
    stats = {"method": "idas_c", "nsteps": st.steps, "nfevals": st.residuals, "njevals": st.jacobians,
             "nlinsetups": st.setups, "nniters": st.newton_iterations, "nncfails": st.newton_failures,
             "netfails": st.error_test_failures, "success": True, "wall_time_s": wall}
    return np.vstack([x0.reshape(1, -1), out]), stats
