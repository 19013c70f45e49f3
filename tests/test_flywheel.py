"""A free rigid flywheel on a revolute joint: the smallest jointed system (one degree of freedom).

Its generated C once failed to compile under -Werror (GCC 12's -Wdangling-pointer on a scalar output
of a called function). Reference: no torque, so theta = omega0 t exactly.
"""

import numpy as np

from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene


def test_free_flywheel_builds_and_turns_at_constant_rate():
    scene = parse_scene("""
name: flywheel
planar: true
bodies:
  - name: wheel
    rigid: {mass: 2.0, inertia: [0, 0, 0.25]}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], u0: 3.0}
outputs:
  theta: {kind: joint_coordinate, body: wheel}
simulation: {t_end: 1.0, n_output: 11, integrator: rk, rk_steps: 2}
""", ".")
    prep = prepare(scene)
    r = simulate_scene(prep, build(prep))
    np.testing.assert_allclose(r.output("theta"), 3.0 * r.t, rtol=0, atol=1e-13)
