"""Integration of a built model: CasADi's integrators drive the compiled functions.

No Python runs inside the integration loop: the integrator is created from
``casadi.external`` functions of the shared library and called once for the
whole output grid; the outputs are evaluated by one mapped call.
"""

from __future__ import annotations

import ctypes
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .model import Layout

log = logging.getLogger(__name__)


Z_ATOL = 1e-10  # absolute tolerance of IDAS's algebraic variables (Newton test only)


class SimulationError(RuntimeError):
    """The integrator failed; the message says where and why."""


@dataclass(frozen=True)
class Options:
    """Integrator choice and tolerances (see docs/scenes.md, ``simulation``)."""

    method: str = "idas"     # idas | cvodes (BDF) | adams (CVODES Adams-Moulton) | rk (fixed-step RK4)
    rtol: float = 1e-8
    atol: float = 1e-10
    rk_steps: int = 10
    max_num_steps: int = 100000


@dataclass(frozen=True)
class SimulationResult:
    t: np.ndarray
    x: np.ndarray          # (n_t, nx)
    y: np.ndarray          # (n_t, ny)
    layout: Layout
    stats: dict = field(default_factory=dict)

    def output(self, name: str) -> np.ndarray:
        return self.y[:, self.layout.y.index(name)]

    def state(self, name: str) -> np.ndarray:
        return self.x[:, self.layout.x.index(name)]


class LoadedModel:
    """The functions of a compiled model library, loaded with ``casadi.external``."""

    def __init__(self, library: str | Path, name: str, layout: Layout, finite_differences=False):
        self.library = str(library)
        self.name = name
        self.layout = layout
        # no jac_* in the library: derivatives by FD (True: of every function; a set: of those functions)
        self.finite_differences = finite_differences
        self._cache: dict = {}

    def cached(self, key, make):
        """``make()``, built once per key for this model (loaded functions, integration loops)."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def function(self, key: str) -> ca.Function:
        fd = self.finite_differences
        opts = {"enable_fd": True} if (key in fd if isinstance(fd, (set, frozenset)) else fd) else {}
        return self.cached(key, lambda: ca.external(f"{self.name}_{key}", self.library, opts))

    def consistent_z(self, t0: float, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
        return np.array(self.function("accel")(t0, x0, p)).ravel()


def integrate(model: LoadedModel, x0: np.ndarray, p: np.ndarray, t_grid: np.ndarray,
              options: Options = Options()) -> SimulationResult:
    """Integrate from ``x0`` over ``t_grid`` (t_grid[0] is the initial time)."""
    t_grid = np.asarray(t_grid, dtype=float)
    t0, tout = float(t_grid[0]), t_grid[1:]
    lay = model.layout
    common = {"max_num_steps": options.max_num_steps}
    if len(x0) == 0:  # everything prescribed (inverse dynamics): nothing to integrate
        xs = np.zeros((len(t_grid), 0))
        return SimulationResult(t_grid, xs, evaluate_outputs(model, t_grid, xs, p), lay,
                                {"method": "none", "nsteps": 0, "wall_time_s": 0.0})
    if options.method == "idas":
        dae = model.function("dae")
        # consistent initial values from the model itself: z0 = (wdot, lambda), xdot0 = ode(x0, z0)
        z0 = model.consistent_z(t0, x0, p)
        xdot0 = np.array(dae(t0, x0, z0, p, np.zeros(0))[0]).ravel()
        # z (accelerations, multipliers) is kept out of the error test; its own absolute
        # tolerance only sets the Newton convergence test and must stay above round-off
        nz = len(z0)
        opts = dict(common, reltol=options.rtol, suppress_algebraic=True, calc_ic=False, init_xdot=list(xdot0),
                    abstolv=[options.atol] * len(x0) + [max(options.atol, Z_ATOL)] * nz)
        integ = ca.integrator("sim", "idas", dae, t0, tout, opts)
        args = {"x0": x0, "z0": z0, "p": p}
    elif options.method in ("cvodes", "adams"):
        lmm = "adams" if options.method == "adams" else "bdf"
        integ = ca.integrator("sim", "cvodes", model.function("ode"), t0, tout,
                              dict(common, reltol=options.rtol, abstol=options.atol, linear_multistep_method=lmm))
        args = {"x0": x0, "p": p}
    elif options.method == "rk":
        return _rk_compiled(model, x0, p, t_grid, options.rk_steps)
    else:
        raise ValueError(f"simulation.integrator: must be idas, cvodes, adams or rk, got {options.method!r}")
    tic = time.perf_counter()
    try:
        res = integ(**args)
    except RuntimeError as e:
        raise SimulationError(f"{options.method} failed: {str(e).splitlines()[-1] if str(e) else e}") from None
    wall = time.perf_counter() - tic
    if not np.all(np.isfinite(np.array(res["xf"]))):
        raise SimulationError(f"{options.method} failed: the state became infinite or NaN "
                              "(for rk: the step is too large for the stiffest mode; raise simulation.rk_steps)")
    xs = np.hstack([np.asarray(x0).reshape(-1, 1), np.array(res["xf"])]).T
    stats = _stats(integ, options.method)
    stats["wall_time_s"] = wall
    y = evaluate_outputs(model, t_grid, xs, p)
    return SimulationResult(t_grid, xs, y, lay, stats)


def _rk_compiled(model: LoadedModel, x0: np.ndarray, p: np.ndarray, t_grid: np.ndarray, k: int) -> SimulationResult:
    """Classical RK4 with ``k`` equal steps per output interval: the library's compiled step, repeated by
    the library's own C loop (``<name>_rk4_integrate``; no Python or CasADi call per step). Needs a
    uniform grid."""
    dt = np.diff(t_grid)
    if not np.allclose(dt, dt[0], rtol=1e-12, atol=0.0):
        raise SimulationError("rk failed: the fixed-step integrator needs equally spaced output times")
    h = float(dt[0]) / k
    nx = len(x0)
    n = k * (len(t_grid) - 1)

    driver = model.cached("rk4_integrate", lambda: _c_driver(model.library, f"{model.name}_rk4_integrate"))
    x0 = np.ascontiguousarray(x0, dtype=float)
    if driver is not None:       # the library's C loop over its compiled step
        out = np.empty((len(t_grid) - 1, nx))
        pc = np.ascontiguousarray(p, dtype=float)
        dp = ctypes.POINTER(ctypes.c_double)
        tic = time.perf_counter()
        flag = driver(x0.ctypes.data_as(dp), float(t_grid[0]), h, n, k, pc.ctypes.data_as(dp), out.ctypes.data_as(dp))
        wall = time.perf_counter() - tic
        if flag:
            raise SimulationError(f"rk failed: the compiled step returned {flag}")
    else:                        # a library without the driver: one CasADi mapaccum over the compiled step
        def make():
            step = model.function("rk4")
            X, P, H = ca.MX.sym("X", nx + 1), ca.MX.sym("P", len(p)), ca.MX.sym("H")
            acc = ca.Function("rk_acc", [X, P, H], [ca.vertcat(step(X[:nx], X[nx], H, P), X[nx] + H)])
            return acc.mapaccum("rk_loop", n, [0], [0])
        loop = model.cached(("rk_loop", n), make)     # built once per step count, reused by later runs
        tic = time.perf_counter()
        res = np.array(loop(ca.DM(np.r_[x0, t_grid[0]]), ca.DM(p), h))
        wall = time.perf_counter() - tic
        out = res[:nx, k - 1::k].T
    if not np.all(np.isfinite(out)) or np.abs(out).max(initial=0.0) > 1e100:
        raise SimulationError("rk failed: the state became infinite or NaN (the step is too large for the "
                              "stiffest mode; raise simulation.rk_steps)")
    xs = np.vstack([x0.reshape(1, -1), out])
    stats = {"method": "rk", "nsteps": n, "nfevals": 4 * n, "success": True, "wall_time_s": wall}
    return SimulationResult(t_grid, xs, evaluate_outputs(model, t_grid, xs, p), model.layout, stats)


def _c_driver(library: str, symbol: str):
    """The library's C integration loop (see templates/model.h.j2) through ctypes, or None if it has none."""
    try:
        fn = getattr(ctypes.CDLL(library), symbol)
    except (OSError, AttributeError):
        return None
    dp = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [dp, ctypes.c_double, ctypes.c_double, ctypes.c_long, ctypes.c_long, dp, dp]
    fn.restype = ctypes.c_int
    return fn


def evaluate_outputs(model: LoadedModel, t_grid: np.ndarray, xs: np.ndarray, p: np.ndarray) -> np.ndarray:
    """All outputs along a trajectory in one mapped call."""
    if not model.layout.y:
        return np.zeros((len(t_grid), 0))
    fo = model.cached(("outputs_map", len(t_grid)), lambda: model.function("outputs").map(len(t_grid)))
    # p goes in once (a mapped function repeats an input of the unmapped size): tiling it costs more in the
    # conversion to DM than the evaluation
    y = np.array(fo(t_grid.reshape(1, -1), xs.T, ca.DM(np.asarray(p, dtype=float)))).T
    from .checks import check_outputs
    try:
        check_outputs(model.layout.y, t_grid, y)
    except ValueError as e:
        raise SimulationError(str(e)) from None
    return y


def _stats(integ: ca.Function, method: str) -> dict:
    try:
        s = integ.stats()
    except RuntimeError:
        return {"method": method}
    keep = ("nsteps", "nfevals", "netfails", "nniters", "nncfails", "nlinsetups", "n_call_jacF", "njevals")
    out = {k: int(s[k]) for k in keep if k in s and isinstance(s[k], (int, float))}
    out["method"] = method
    out["success"] = bool(s.get("success", True))
    return out
