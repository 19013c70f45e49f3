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
    """The integrator failed; the message says where and why. ``partial``: the trajectory up to the
    failure (a SimulationResult, or None), ``t_reached`` its last time (symflex.failure)."""

    def __init__(self, message: str, partial=None):
        super().__init__(message)
        self.partial = partial
        self.t_reached = float(partial.t[-1]) if partial is not None and len(partial.t) else None


def _failure(message, model, p, t_grid, xs, U=None) -> SimulationError:
    """A SimulationError carrying the states ``xs`` (the first output times of ``t_grid``) and their outputs."""
    n = len(xs)
    t = np.asarray(t_grid, dtype=float)[:n]
    try:
        y = evaluate_outputs(model, t, xs, p) if U is None else evaluate_outputs(model, t, xs, p, U[:n - 1])
    except SimulationError as e:          # outputs not finite part of the way: keep the finite part
        return SimulationError(message, e.partial)
    except (RuntimeError, ValueError):
        y = np.full((n, len(model.layout.y)), np.nan)
    return SimulationError(message, SimulationResult(t, xs, y, model.layout) if n else None)


@dataclass(frozen=True)
class Options:
    """Integrator choice and tolerances (see docs/scenes.md, ``simulation``)."""

    method: str = "idas"     # idas | cvodes (BDF) | adams (CVODES Adams-Moulton) | rk (fixed-step RK4) | idas_c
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

    def consistent_z(self, t0: float, x0: np.ndarray, p: np.ndarray, u0=None) -> np.ndarray:
        return np.array(self.function("accel")(t0, x0, p, self.u_or_default(t0, p, u0))).ravel()

    @property
    def n_inputs(self) -> int:
        return len(self.layout.u)

    def u_or_default(self, t: float, p: np.ndarray, u=None) -> np.ndarray:
        """``u``, or the inputs' scene defaults at ``t`` (an empty vector without inputs)."""
        if u is not None:
            return np.asarray(u, dtype=float).ravel()
        if not self.n_inputs:
            return np.zeros(0)
        return np.array(self.function("input_default")(t, p)).ravel()

    def with_defaults(self, key: str) -> ca.Function:
        """The DAE or ODE function (t, x, z, p, u[0]) with the inputs' defaults (compiled
        ``input_default``) in place of u; the function itself if the model has no inputs."""
        f = self.function(key)
        if not self.n_inputs:
            return f

        def make():
            d = self.function("input_default")
            t, x, z = ca.MX.sym("t"), ca.MX.sym("x", f.numel_in(1)), ca.MX.sym("z", f.numel_in(2))
            p = ca.MX.sym("p", f.numel_in(3))
            return ca.Function(f"{key}_default", [t, x, z, p, ca.MX.sym("u", 0)], f.call([t, x, z, p, d(t, p)]),
                               ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])
        return self.cached(("default", key), make)


def input_grid(model: LoadedModel, t_grid: np.ndarray, p: np.ndarray, u) -> np.ndarray | None:
    """The inputs held over each output interval, (n_t - 1, n_u), from ``u``: None (the scene's defaults:
    returns None), an array of one row per interval or per output time (the last row then unused), or a
    constant vector."""
    nu, n = model.n_inputs, len(t_grid) - 1
    if u is None:
        return None
    if callable(u):
        raise TypeError("input_grid: a callable u is handled by integrate (a sampled feedback loop)")
    U = np.asarray(u, dtype=float)
    if not nu:
        raise ValueError(f"u: the model has no inputs, got an array of shape {U.shape}")
    if U.ndim == 1 and U.shape == (nu,):
        U = np.tile(U, (n, 1))
    if U.ndim == 1 and nu == 1:
        U = U.reshape(-1, 1)
    if U.ndim != 2 or U.shape[1] != nu or U.shape[0] not in (n, n + 1):
        raise ValueError(f"u: expected ({n} or {n + 1}, {nu}) values (one row per output interval or time, "
                         f"one column per input {list(model.layout.u)}), got shape {U.shape}")
    if not np.all(np.isfinite(U)):
        raise ValueError("u: every input value must be finite")
    _check_bounds(model.layout, U)
    return np.ascontiguousarray(U[:n])


def _check_bounds(layout, U) -> None:
    for k, e in enumerate(layout.u_entries):
        lo, hi = e.get("min"), e.get("max")
        bad = (U[:, k] < lo) if lo is not None else np.zeros(len(U), bool)
        bad |= (U[:, k] > hi) if hi is not None else False
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"u: input {layout.u[k]!r} must lie within [{lo}, {hi}], got {U[i, k]:g} in row {i}")


def integrate(model: LoadedModel, x0: np.ndarray, p: np.ndarray, t_grid: np.ndarray,
              options: Options = Options(), u=None) -> SimulationResult:
    """Integrate from ``x0`` over ``t_grid`` (t_grid[0] is the initial time).

    ``u``: None (the inputs follow their scene defaults, continuous in t), an array of values held
    over each output interval ((n_t - 1) or n_t rows, one column per input; a zero-order hold), or a
    callable ``u(t, x) -> values`` sampled at each output time and held over the interval that
    follows (a sampled feedback controller: one integrator call per interval)."""
    t_grid = np.asarray(t_grid, dtype=float)
    if callable(u):
        return _feedback(model, x0, p, t_grid, options, u)
    U = input_grid(model, t_grid, p, u)
    return _integrate(model, x0, p, t_grid, options, U)


def sundials_integrator(model: LoadedModel, x0: np.ndarray, p: np.ndarray, t_grid: np.ndarray,
                        options: Options, U=None, linear_solver: str | None = None) -> tuple:
    """The CasADi integrator :func:`integrate` calls once for the whole grid, and its arguments.

    Parameters
    ----------
    model, x0, p, t_grid, options, U
        As for :func:`integrate` (``options.method`` idas, cvodes or adams; ``U`` held inputs or None).
    linear_solver : str, optional
        CasADi's solver of the Newton systems (None: its default).

    Returns
    -------
    (casadi.Function, dict)
        The integrator and its keyword arguments (``x0``, ``p``; ``z0`` for IDAS; ``u`` when held);
        symflex.fastrun serializes this integrator for warm runs that do not import CasADi.
    """
    t0, tout = float(t_grid[0]), t_grid[1:]
    common = {"max_num_steps": options.max_num_steps}
    if linear_solver:               # CasADi's solver of the Newton systems (benchmarks/bench_implicit.py)
        common["linear_solver"] = linear_solver
    held = U is not None
    u_int = U.T if held else np.zeros((0, len(tout)))        # the integrators' piecewise-constant u
    key_args = {"u": u_int} if u_int.size else {}
    if options.method == "idas":
        dae = model.function("dae") if held or not model.n_inputs else model.with_defaults("dae")
        # consistent initial values from the model itself: z0 = (wdot, lambda), xdot0 = ode(x0, z0)
        u0 = U[0] if held else model.u_or_default(t0, p)
        z0 = model.consistent_z(t0, x0, p, u0)
        xdot0 = np.array(model.function("dae")(t0, x0, z0, p, u0)[0]).ravel()
        # z (accelerations, multipliers) is kept out of the error test; its own absolute
        # tolerance only sets the Newton convergence test and must stay above round-off
        nz = len(z0)
        opts = dict(common, reltol=options.rtol, suppress_algebraic=True, calc_ic=False, init_xdot=list(xdot0),
                    abstolv=[options.atol] * len(x0) + [max(options.atol, Z_ATOL)] * nz)
        return ca.integrator("sim", "idas", dae, t0, tout, opts), dict(x0=x0, z0=z0, p=p, **key_args)
    if options.method in ("cvodes", "adams"):
        lmm = "adams" if options.method == "adams" else "bdf"
        ode = model.function("ode") if held or not model.n_inputs else model.with_defaults("ode")
        integ = ca.integrator("sim", "cvodes", ode, t0, tout,
                              dict(common, reltol=options.rtol, abstol=options.atol, linear_multistep_method=lmm))
        return integ, dict(x0=x0, p=p, **key_args)
    raise ValueError(f"simulation.integrator: must be idas, cvodes, adams or rk, got {options.method!r}")


def _integrate(model, x0, p, t_grid, options, U):
    lay = model.layout
    held = U is not None
    if len(x0) == 0:  # everything prescribed (inverse dynamics): nothing to integrate
        xs = np.zeros((len(t_grid), 0))
        return SimulationResult(t_grid, xs, evaluate_outputs(model, t_grid, xs, p, U), lay,
                                {"method": "none", "nsteps": 0, "wall_time_s": 0.0})
    if options.method == "idas" and held and model.n_inputs:
        return _idas_held(model, x0, p, t_grid, options, U)
    if options.method == "rk":
        return _rk_compiled(model, x0, p, t_grid, options.rk_steps, U)
    if options.method == "idas_c":
        from .idas_c import DriverError, run
        try:
            xs, stats = run(model.library, model.name, x0, p, t_grid, options.rtol, options.atol,
                            options.max_num_steps, U)
        except DriverError as e:
            raise SimulationError(str(e)) from None
        return SimulationResult(t_grid, xs, evaluate_outputs(model, t_grid, xs, p, U), lay, stats)
    integ, args = sundials_integrator(model, x0, p, t_grid, options, U)
    tic = time.perf_counter()
    try:
        res = integ(**args)
    except RuntimeError as e:
        from .failure import partial_states     # how far it got: one output interval at a time
        xs = partial_states(lambda k, x: _integrate(model, x, p, t_grid[k:k + 2], options,
                                                    None if U is None else U[k:k + 1]).x[-1], x0, len(t_grid) - 1)
        msg = f"{options.method} failed: {str(e).splitlines()[-1] if str(e) else e}"
        raise (SimulationError(msg) if xs is None else _failure(msg, model, p, t_grid, xs, U)) from None
    wall = time.perf_counter() - tic
    xs = np.hstack([np.asarray(x0).reshape(-1, 1), np.array(res["xf"])]).T
    if not np.all(np.isfinite(xs)):
        from .failure import finite_rows
        raise _failure(f"{options.method} failed: the state became infinite or NaN", model, p, t_grid,
                       xs[:finite_rows(xs)], U)
    stats = _stats(integ, options.method)
    stats["wall_time_s"] = wall
    y = evaluate_outputs(model, t_grid, xs, p, U)
    return SimulationResult(t_grid, xs, y, lay, stats)


def _idas_held(model, x0, p, t_grid, options, U) -> SimulationResult:
    """IDAS with inputs held per interval: one integrator per interval, each started from consistent
    (z, xdot) computed by the model (IDAS keeps its algebraic variables across a jump of u, and then fails
    its error test; its own consistent-initialization search can fail on the jump as well)."""
    f = model.function("dae")
    nx, nz = f.numel_in(1), f.numel_in(2)
    base = {"max_num_steps": options.max_num_steps, "reltol": options.rtol, "suppress_algebraic": True,
            "calc_ic": False, "abstolv": [options.atol] * nx + [max(options.atol, Z_ATOL)] * nz}
    xs, stats, wall = [np.asarray(x0, dtype=float)], {"method": "idas", "nsteps": 0}, 0.0
    for k in range(len(t_grid) - 1):
        t0, t1 = float(t_grid[k]), float(t_grid[k + 1])
        z0 = model.consistent_z(t0, xs[-1], p, U[k])
        xdot0 = np.array(f(t0, xs[-1], z0, p, U[k])[0]).ravel()
        integ = ca.integrator("sim_held", "idas", f, t0, [t1], dict(base, init_xdot=list(xdot0)))
        tic = time.perf_counter()
        try:
            res = integ(x0=xs[-1], z0=z0, p=p, u=U[k])
        except RuntimeError as e:
            raise SimulationError(f"idas failed in [{t0:g}, {t1:g}] s: "
                                  f"{str(e).splitlines()[-1] if str(e) else e}") from None
        wall += time.perf_counter() - tic
        xs.append(np.array(res["xf"]).ravel())
        stats["nsteps"] += int(_stats(integ, "idas").get("nsteps", 0))
    xs = np.array(xs)
    if not np.all(np.isfinite(xs)):
        raise SimulationError("idas failed: the state became infinite or NaN")
    stats["wall_time_s"] = wall
    return SimulationResult(t_grid, xs, evaluate_outputs(model, t_grid, xs, p, U), model.layout, stats)


def _feedback(model, x0, p, t_grid, options, controller) -> SimulationResult:
    """A sampled feedback loop: u_k = controller(t_k, x_k), held over [t_k, t_k+1]."""
    if not model.n_inputs:
        raise ValueError("u: the model has no inputs; a controller needs the scene's `inputs`")
    xs, U = [np.asarray(x0, dtype=float)], []
    stats = {"method": options.method, "nsteps": 0, "wall_time_s": 0.0}
    for k in range(len(t_grid) - 1):
        uk = np.asarray(controller(float(t_grid[k]), xs[-1].copy()), dtype=float).reshape(1, -1)
        U.append(input_grid(model, t_grid[k:k + 2], p, uk)[0])
        r = _integrate(model, xs[-1], p, t_grid[k:k + 2], options, np.array(U[-1:]))
        xs.append(r.x[-1])
        stats["nsteps"] += int(r.stats.get("nsteps", 0))
        stats["wall_time_s"] += float(r.stats.get("wall_time_s", 0.0))
    xs, U = np.array(xs), np.array(U)
    return SimulationResult(t_grid, xs, evaluate_outputs(model, t_grid, xs, p, U), model.layout, stats)


def _rk_compiled(model: LoadedModel, x0: np.ndarray, p: np.ndarray, t_grid: np.ndarray, k: int,
                 U=None) -> SimulationResult:
    """Classical RK4 with ``k`` equal steps per output interval: the library's compiled step, repeated by
    the library's own C loop (``<name>_rk4_integrate``, or ``_rk4_integrate_u`` with held inputs; no
    Python or CasADi call per step). Needs a uniform grid."""
    dt = np.diff(t_grid)
    if not np.allclose(dt, dt[0], rtol=1e-12, atol=0.0):
        raise SimulationError("rk failed: the fixed-step integrator needs equally spaced output times")
    h = float(dt[0]) / k
    nx = len(x0)
    n = k * (len(t_grid) - 1)
    held = U is not None
    sym = f"{model.name}_rk4_integrate" + ("_u" if held else "")
    driver = model.cached("rk4_integrate" + ("_u" if held else ""), lambda: _c_driver(model.library, sym, held))
    x0 = np.ascontiguousarray(x0, dtype=float)
    if driver is not None:       # the library's C loop over its compiled step
        out = np.empty((len(t_grid) - 1, nx))
        pc = np.ascontiguousarray(p, dtype=float)
        dp = ctypes.POINTER(ctypes.c_double)
        extra = (np.ascontiguousarray(np.repeat(U, k, axis=0)).ctypes.data_as(dp),) if held else ()
        tic = time.perf_counter()
        flag = driver(x0.ctypes.data_as(dp), float(t_grid[0]), h, n, k, *extra, pc.ctypes.data_as(dp),
                      out.ctypes.data_as(dp))
        wall = time.perf_counter() - tic
        if flag:
            raise SimulationError(f"rk failed: the compiled step returned {flag}")
    else:                        # a library without the driver: one CasADi mapaccum over the compiled step
        nu = model.n_inputs

        def make():
            step = model.function("rk4_default" if nu and not held else "rk4")
            X, P, H, Uk = ca.MX.sym("X", nx + 1), ca.MX.sym("P", len(p)), ca.MX.sym("H"), ca.MX.sym("U", nu)
            xn = step(X[:nx], X[nx], H, P) if nu and not held else step(X[:nx], X[nx], H, P, Uk)
            acc = ca.Function("rk_acc", [X, P, Uk, H], [ca.vertcat(xn, X[nx] + H)])
            return acc.mapaccum("rk_loop", n, [0], [0])
        loop = model.cached(("rk_loop", n, held), make)     # built once per step count, reused by later runs
        Uk = np.repeat(U, k, axis=0).T if held else np.zeros((nu, n))
        tic = time.perf_counter()
        res = np.array(loop(ca.DM(np.r_[x0, t_grid[0]]), ca.DM(p), ca.DM(Uk), h))
        wall = time.perf_counter() - tic
        out = res[:nx, k - 1::k].T
    xs = np.vstack([x0.reshape(1, -1), out])
    if not np.all(np.isfinite(out)) or np.abs(out).max(initial=0.0) > 1e100:
        from .failure import finite_rows
        raise _failure("rk failed: the state became infinite or NaN (the step is too large for the "
                       "stiffest mode; raise simulation.rk_steps)", model, p, t_grid, xs[:finite_rows(xs)], U)
    stats = {"method": "rk", "nsteps": n, "nfevals": 4 * n, "success": True, "wall_time_s": wall}
    return SimulationResult(t_grid, xs, evaluate_outputs(model, t_grid, xs, p, U), model.layout, stats)


def _c_driver(library: str, symbol: str, held: bool = False):
    """The library's C integration loop (see templates/model.h.j2) through ctypes, or None if it has none;
    ``held``: the loop that takes the inputs per step (``_rk4_integrate_u``)."""
    try:
        fn = getattr(ctypes.CDLL(library), symbol)
    except (OSError, AttributeError):
        return None
    dp = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [dp, ctypes.c_double, ctypes.c_double, ctypes.c_long, ctypes.c_long] + [dp] * (3 if held else 2)
    fn.restype = ctypes.c_int
    return fn


def input_values(model: LoadedModel, t_grid: np.ndarray, p: np.ndarray, U=None) -> np.ndarray:
    """The inputs at each output time, (n_t, n_u): the held values (the last interval's at the last time),
    or the scene defaults."""
    nu = model.n_inputs
    if U is not None:
        return np.vstack([U, U[-1:]]) if len(U) else np.zeros((len(t_grid), nu))
    if not nu:
        return np.zeros((len(t_grid), 0))
    d = model.cached(("input_default_map", len(t_grid)), lambda: model.function("input_default").map(len(t_grid)))
    return np.array(d(t_grid.reshape(1, -1), ca.DM(np.asarray(p, dtype=float)))).T.reshape(len(t_grid), nu)


def evaluate_outputs(model: LoadedModel, t_grid: np.ndarray, xs: np.ndarray, p: np.ndarray, U=None) -> np.ndarray:
    """All outputs along a trajectory in one mapped call (``U``: the held inputs, None for the defaults)."""
    if not model.layout.y:
        return np.zeros((len(t_grid), 0))
    fo = model.cached(("outputs_map", len(t_grid)), lambda: model.function("outputs").map(len(t_grid)))
    uv = input_values(model, t_grid, p, U)
    # p goes in once (a mapped function repeats an input of the unmapped size): tiling it costs more in the
    # conversion to DM than the evaluation
    y = np.array(fo(t_grid.reshape(1, -1), xs.T, ca.DM(np.asarray(p, dtype=float)), uv.T)).T
    from .checks import check_outputs
    try:
        check_outputs(model.layout.y, t_grid, y)
    except ValueError as e:
        from .failure import finite_rows
        k = finite_rows(y)
        raise SimulationError(str(e), SimulationResult(t_grid[:k], xs[:k], y[:k], model.layout)) from None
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
