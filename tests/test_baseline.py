"""Every example gives the trajectories it gave before the one-system-path refactoring.

The old outputs are stored as data (tests/data/baseline/*.npz, written by capture.py with the
code before the change): with the scene's own integrator and with fixed-step RK4, whose step
sequence does not depend on round-off. The bound 1e-12 (relative to each output's largest
magnitude, with a floor of 1e-4 of the largest value, for quantities that stay at round-off level) is the
issue's: the same equations, assembled through one path, may differ only by round-off. That holds
for RK4. An adaptive integrator (IDAS, CVODES) turns round-off into another step sequence, so its
trajectories can differ by what its error control admits: they are held to 10 rtol. Operation counts
(expanded to SX where a function is composed of calls) must be equal or lower.
"""

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
DATA = HERE / "data" / "baseline"
sys.path.insert(0, str(DATA))
import capture  # noqa: E402

NAMES = sorted(p.stem for p in DATA.glob("*.npz"))

# every example twice (its own integrator and RK4): about 80 s, run in CI with the slow cases
pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", NAMES)
def test_example_trajectories_and_counts_are_unchanged(name):
    old = np.load(DATA / f"{name}.npz")
    new = capture.capture(HERE.parent / "examples" / f"{name}.yaml", Path(os.environ["SYMFLEX_CACHE"]))
    assert list(new["y_names"]) == list(old["y_names"])
    assert list(new["x_names"]) == list(old["x_names"])
    rtol = capture.load_scene(HERE.parent / "examples" / f"{name}.yaml").simulation.rtol
    adaptive = str(old["method"]) != "rk"
    for key in ("y_own", "y_rk", "x_rk"):
        a, b = old[key], new[key]
        assert a.shape == b.shape, key
        scale = np.maximum(np.abs(a).max(axis=0, initial=0.0), 1e-4 * np.abs(a).max(initial=1e-300))
        bound = 10 * rtol if key == "y_own" and adaptive else 1e-12
        assert np.max(np.abs(a - b) / scale, initial=0.0) <= bound, key
    co, cn = json.loads(str(old["ops"])), json.loads(new["ops"])
    for key in ("dae", "mass", "force", "outputs"):
        assert cn[key] <= co[key], (key, co[key], cn[key])
