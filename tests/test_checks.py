"""Nothing non-finite becomes a result: expressions are checked over the run, outputs along it.

Before these checks, a prescribed angle such as sqrt(-1) or log(0) ran to the end with exit 0 and
wrote NaN positions to results.csv.
"""

import numpy as np
import pytest

from symflex.checks import check_outputs
from symflex.pipeline import prepare
from symflex.scene import parse_scene
from symflex.validate import SceneError

HUB = """
name: hub
parameters: {{Os: 4.0}}
bodies:
  - name: beam
    beam: {{length: 1.0, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y], modes: 2}}
planar: true
motion: {{type: prescribed, position: [0, 0, 0], axis: [0, 0, 1], angle: "{angle}"}}
loads: [{{type: force, point: tip, value: ["{force}", 0, 0]}}]
outputs: {{tip: {{kind: position, point: tip, component: x}}}}
simulation: {{t_end: 1.0, n_output: 11, integrator: rk}}
"""


@pytest.mark.parametrize("angle,force,key", [
    ("sqrt(-1)", "0", "motion.angle"),
    ("log(0)", "0", "motion.angle"),
    ("t/0", "0", "motion.angle"),
    ("2^2^2^2^2^2^2", "0", "motion.angle"),
    ("Os*t", "1/(t - 0.5)", "loads[0].value[0]"),      # finite at t = 0, infinite half way
    ("Os*t", "exp(1000*t)", "loads[0].value[0]"),      # overflows late in the run
])
def test_non_finite_expressions_are_errors_that_name_their_key(angle, force, key):
    sc = parse_scene(HUB.format(angle=angle, force=force), ".")
    with pytest.raises(SceneError, match=key.replace("[", r"\[").replace("]", r"\]")):
        prepare(sc)


def test_finite_expressions_pass():
    prepare(parse_scene(HUB.format(angle="Os*t", force="piecewise(t < 0.5, 1, 0)"), "."))


def test_non_finite_outputs_are_errors_that_name_the_output():
    y = np.array([[0.0, 1.0], [np.nan, 2.0], [np.nan, np.inf]])
    with pytest.raises(ValueError, match=r"outputs.a from t = 0.5 s, outputs.b from t = 1 s"):
        check_outputs(("a", "b"), np.array([0.0, 0.5, 1.0]), y)
    check_outputs(("a",), np.array([0.0]), np.zeros((1, 1)))
