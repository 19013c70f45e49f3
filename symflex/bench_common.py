"""What the stages of ``symflex bench`` (:mod:`symflex.bench`) share.

The settings (full and quick), the reference solution's tolerances and methods, the definitions of the
measured quantities (error, time, steps, atol scaled by the states; docs/bench.md) and :class:`BenchRun`, what
every stage of one benchmark reads.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .run import simulate_scene
from .scene import Scene
from .simulate import Options, SimulationResult

REF_RTOL = 1e-12          # the reference solution
CHECK_RTOL = 1e-13        # ... and the runs its error is estimated against
REF_METHODS = ("adams", "idas")   # the reference's method (the first that succeeds); checks use both
REF_MAX_STEPS = 10 ** 6   # max_num_steps of the reference and its checks
ATOL_FACTOR = 1e-2        # atol = rtol * ATOL_FACTOR * state scale
MAX_BEAM_MODES = 40       # what the scene validator allows per plane
DIVERGED = 1.0            # a relative error above this is a diverged run, left out of the diagram
N_EVAL = 10000            # states per timed call of the mapped force function
METHOD_LABELS = {"idas": "IDAS (BDF)", "cvodes": "CVODES (BDF)", "adams": "CVODES (Adams)", "rk": "RK4 (fixed step)",
                 "idas_c": "IDAS (generated C driver)"}


@dataclass(frozen=True)
class Settings:
    """What a benchmark runs: rtols of the error-controlled integrators, RK4 steps per output interval,
    repeats of each timed run and the mode counts of the model axis."""

    tolerances: tuple
    rk_steps: tuple
    repeats: int
    mode_counts: tuple


FULL = Settings(tolerances=(1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10), rk_steps=(1, 2, 4, 8, 16, 32),
                repeats=5, mode_counts=(1, 2, 4, 8))
QUICK = Settings(tolerances=(1e-3, 1e-4, 1e-6, 1e-8, 1e-10), rk_steps=(1, 4, 16), repeats=3, mode_counts=(1, 2))


def relative_error(y: np.ndarray, y_ref: np.ndarray) -> float:
    """max |y - y_ref| / max |y_ref| over the output grid (absolute if y_ref is identically zero)."""
    scale = float(np.abs(y_ref).max())
    err = float(np.abs(np.asarray(y) - y_ref).max())
    return err / scale if scale > 0 else err


def state_scale(x: np.ndarray) -> float:
    """The median over the states of max_t |x_i(t)| (1.0 if that is zero)."""
    s = float(np.median(np.abs(x).max(axis=0)))
    return s if s > 0 and np.isfinite(s) else 1.0


def tolerance_options(method: str, rtol: float, scale: float, max_num_steps: int) -> Options:
    """Options of ``method`` at ``rtol``, with atol = rtol * ATOL_FACTOR * ``scale`` (the state scale)."""
    return Options(method, rtol, rtol * ATOL_FACTOR * scale, max_num_steps=max_num_steps)


def timed_runs(prep, b, opt: Options, repeats: int) -> tuple[SimulationResult, float]:
    """Run ``repeats`` times; the last result and the median integration wall time."""
    times, res = [], None
    for _ in range(repeats):
        res = simulate_scene(prep, b, opt)
        times.append(res.stats["wall_time_s"])
    return res, statistics.median(times)


def steps_taken(res: SimulationResult, opt: Options) -> int:
    """The integrator's internal steps (RK4: steps per output interval times intervals)."""
    if opt.method == "rk":
        return opt.rk_steps * (len(res.t) - 1)
    return int(res.stats.get("nsteps", -1))


@dataclass(frozen=True)
class BenchRun:
    """What every stage of one benchmark reads: the scene's own model, options and state scale."""

    scene: Scene
    output: str                 # the measured output
    settings: Settings
    cache: Path                 # the fresh build cache of the model axis
    prep: object                # pipeline.Prepared of the scene's own configuration
    b: object                   # ... and its pipeline.Build
    own_opt: Options            # the scene's own integrator settings
    pilot: SimulationResult     # a run with them
    scale: float                # the state scale of the pilot run (see state_scale)
    say: object                 # the progress callback
    skipped: list               # (stage, what, why) of every run that failed or diverged, appended to
