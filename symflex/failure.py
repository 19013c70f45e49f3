"""What a failed integration leaves: the trajectory up to the failure, and the reason in words.

When an integrator fails, :mod:`symflex.simulate` raises a
:class:`~symflex.simulate.SimulationError` carrying the part of the output grid it reached
(:func:`partial_states` re-integrates interval by interval from the start to find it, since
SUNDIALS returns nothing from a failed call over the whole grid). ``symflex run`` writes that
part as ``results.partial.csv`` with ``"status": "failed"`` in ``summary.json``, and
:func:`explain` turns the solver's flag into a sentence: the time reached, the stiffest mode
against the step, and the scene key to change.
"""

from __future__ import annotations

import contextvars
import logging
import math
import re
import time

import numpy as np

log = logging.getLogger(__name__)

_INSIDE = contextvars.ContextVar("symflex_partial", default=False)
BUDGET_S = 30.0
"""Longest time spent re-integrating to find how far a failed run got."""


def partial_states(step, x0, n_intervals: int, budget_s: float = BUDGET_S) -> np.ndarray | None:
    """The states at the output times up to a failure, by integrating one output interval at a time.

    Parameters
    ----------
    step : callable
        ``step(k, x) -> x_next``: the state at output time k + 1 from ``x`` at output time k (raises
        on failure).
    x0 : array_like
        The initial state.
    n_intervals : int
        Output intervals in the grid.
    budget_s : float
        Wall time after which the search stops (what was reached is kept).

    Returns
    -------
    (k + 1, nx) ndarray or None
        The states at output times 0..k, the last one reached; None when called from inside such
        a search (a failing interval does not search again).
    """
    if _INSIDE.get():
        return None
    token = _INSIDE.set(True)
    try:
        xs = [np.asarray(x0, dtype=float)]
        tic = time.perf_counter()
        for k in range(n_intervals):
            if time.perf_counter() - tic > budget_s:
                log.warning("stopped looking for the failure after %.0f s at output %d", budget_s, k)
                break
            try:
                x = np.asarray(step(k, xs[-1]), dtype=float).ravel()
            except (RuntimeError, ValueError, ArithmeticError):
                break
            if not (np.all(np.isfinite(x)) and np.abs(x).max(initial=0.0) <= 1e100):
                break
            xs.append(x)
        return np.array(xs)
    finally:
        _INSIDE.reset(token)


def finite_rows(a: np.ndarray, limit: float = 1e100) -> int:
    """Number of leading rows of ``a`` whose entries are all finite and at most ``limit`` in magnitude."""
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] == 0:
        return 0
    ok = np.all(np.isfinite(a) & (np.abs(np.nan_to_num(a, nan=np.inf)) <= limit), axis=1)
    return int(np.argmin(ok)) if not ok.all() else len(ok)


_FLAG = re.compile(r'returned "([A-Z_]+)"')


def stiffest_mode_hz(prep) -> tuple[float, str] | None:
    """The highest modal frequency over the bodies of ``prep`` and its body's name (None without modes)."""
    best = None
    for pt in getattr(prep, "parts", ()):
        f = pt.body.frequencies_hz
        if f is not None and len(f) and (best is None or float(np.max(f)) > best[0]):
            best = (float(np.max(f)), pt.spec.name)
    return best


def explain(err, prep) -> str:
    """The failure of ``err`` (a SimulationError) in words, for the scene of ``prep``.

    Parameters
    ----------
    err : SimulationError
        With ``t_reached`` (the last output time reached) when known.
    prep : Prepared
        The scene and its bodies (for the stiffest mode and the step).

    Returns
    -------
    str
        One paragraph: what failed, when, the stiffest mode against the step, which key to change.
    """
    sim = prep.scene.simulation
    msg = str(err)
    dt = sim.t_end / (sim.n_output - 1)
    reached = getattr(err, "t_reached", None)
    parts = [msg]
    if reached is not None:
        nxt = min(reached + dt, sim.t_end)
        parts.append(f"The run reached t = {reached:.6g} s of {sim.t_end:g} s; the failure lies before "
                     f"t = {nxt:.6g} s.")
    mode = stiffest_mode_hz(prep) if " failed" in msg else None    # a solver's failure, not a range check
    m = _FLAG.search(msg)
    flag = m.group(1) if m else None
    if mode is not None:
        f, body = mode
        period = 1.0 / f if f > 0 else math.inf
        if sim.integrator == "rk":
            h = dt / sim.rk_steps
            need = math.ceil(dt * 2 * math.pi * f / 2.78) if math.isfinite(period) else sim.rk_steps
            parts.append(f"The stiffest mode ({f:.4g} Hz, body {body}, period {period:.3g} s) needs RK4 steps "
                         f"below {2.78 / (2 * math.pi * f):.3g} s for stability; the step is {h:.3g} s "
                         f"(simulation.t_end / (n_output - 1) / rk_steps). Raise simulation.rk_steps to at least "
                         f"{max(need, sim.rk_steps + 1)}, or use integrator: idas.")
        else:
            per_interval = dt / period if math.isfinite(period) else 0.0
            parts.append(f"The stiffest mode is {f:.4g} Hz (body {body}, period {period:.3g} s, "
                         f"{per_interval:.3g} periods per output interval of {dt:.3g} s).")
    if flag in ("IDA_TOO_MUCH_WORK", "CV_TOO_MUCH_WORK"):
        parts.append(f"The integrator took simulation.max_num_steps = {sim.max_num_steps} steps within one "
                     "output interval: raise simulation.max_num_steps, or n_output (shorter intervals), or "
                     "loosen simulation.rtol.")
    elif flag in ("IDA_TOO_MUCH_ACC", "CV_TOO_MUCH_ACC"):
        parts.append("The tolerances are tighter than the arithmetic allows: raise simulation.rtol or atol.")
    elif flag is not None or "infinite or NaN" in msg or "not finite" in msg:
        if sim.integrator != "rk":
            parts.append("The state diverged or the equations could not be solved at some step (convergence "
                         "or residual failures): check the scene's values (moduli, springs, masses, loads, "
                         "initial state) for physically absurd ones, or tighten simulation.rtol.")
    return " ".join(parts)
