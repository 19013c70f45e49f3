"""Capture every example's trajectories and operation counts as test data.

Run once with the code whose behaviour is to be kept (``python tests/data/baseline/capture.py``);
tests/test_baseline.py compares the current code's results with the stored ones. (The stored
``ops`` of the bundled data were counted with the old code's own model builders, by the same rule.) Each example is
simulated with its own integrator and with fixed-step RK4 (whose step sequence does not depend on
round-off, so the two codes can be compared to round-off).
"""

from __future__ import annotations

import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
EXAMPLES = HERE.parents[2] / "examples"
RK_STEPS_MAX = 4000        # total RK4 steps of the fixed-step run


def load_scene(path):
    from symflex.scene import load_scene as _load
    return _load(path)


def _ops(f) -> int:
    """Operations of a function: its instructions, expanded to SX where it is composed of calls."""
    try:
        return int(f.expand().n_instructions())
    except RuntimeError:     # holds a linear solver or an external: its own instructions
        return int(f.n_instructions())


def operation_counts(prep) -> dict:
    """Expanded operation counts of the model's residual, outputs, mass matrix and forces."""
    from symflex.pipeline import derive, lower
    model = lower(prep, derive(prep))
    return {k: _ops(model.functions[k]) for k in ("dae", "outputs", "mass", "force")}


def capture(scene_path: Path, cache: Path) -> dict:
    from symflex.pipeline import build, prepare
    from symflex.run import simulate_scene
    from symflex.scene import load_scene
    from symflex.simulate import Options
    scene = load_scene(scene_path)
    prep = prepare(scene)
    b = build(prep, cache)
    sim = prep.scene.simulation
    own = simulate_scene(prep, b)
    n_out = sim.n_output - 1
    k = max(1, min(sim.rk_steps, RK_STEPS_MAX // n_out))
    rk = simulate_scene(prep, b, Options("rk", sim.rtol, sim.atol, k, sim.max_num_steps))
    counts = {row["key"]: row["instructions"] for row in b.manifest["functions"]}
    return {"t": own.t, "y_own": own.y, "x_own": own.x, "y_rk": rk.y, "x_rk": rk.x,
            "y_names": np.array(own.layout.y), "x_names": np.array(own.layout.x),
            "rk_steps": k, "method": sim.integrator, "counts": json.dumps(counts),
            "ops": json.dumps(operation_counts(prep))}


def main(argv=None) -> None:
    names = sys.argv[1:] if argv is None else argv
    paths = [EXAMPLES / f"{n}.yaml" for n in names] if names else sorted(EXAMPLES.glob("*.yaml"))
    with tempfile.TemporaryDirectory() as cache:
        for path in paths:
            data = capture(path, Path(cache))
            np.savez_compressed(HERE / f"{path.stem}.npz", **data)
            print(f"{path.stem}: {len(data['t'])} samples, {data['method']} and rk x{data['rk_steps']}, "
                  f"counts {data['counts']}", flush=True)


if __name__ == "__main__":
    main()
