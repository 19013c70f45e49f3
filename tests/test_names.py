"""Any identifier the scene validator accepts works as a body, point, node or loop name.

Names that look like internal parameter fields (``param``, ``C_tip``, ``g_x``,
``loop_stabilization``), C keywords and symbols (``int``, ``main``, ``NULL``) or state names
(``x``) must give the same results as neutral names: the parameter vector is laid out by typed
entries, never by parsing names, and names reach the C code only as strings.
"""

import json

import numpy as np
import pytest

from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene
from symflex.simulate import Options

ODD = ["param", "C_tip", "g_x", "loop_stabilization", "int", "main", "NULL", "x"]

TWO_MASS = """
name: names_two_mass
parameters: {{r_x: 3.0, Os: 1.0}}
bodies:
  - name: {body}
    lumped:
      masses: [1.0, 2.0]
      positions: [[0, 0], [1, 0]]
      names: [{a}, {b}]
      springs: [[{a}, {b}, 400.0]]
    frame: buckens
    damping_ratio: 0.01
planar: true
gravity: [0, -9.81, 0]
initial: {{angular_velocity: [0, 0, 6.0], velocity: [0.1, 0.0, 0.0], modes: [0.02]}}
loads:
  - {{type: force, body: {body}, point: {b}, frame: inertial, value: ["0.1*Os*sin(t)", 0, 0]}}
outputs:
  stretch: {{kind: elongation, body: {body}, points: [{a}, {b}]}}
  pos: {{kind: position, body: {body}, point: {b}, component: x}}
  energy: {{kind: energy}}
simulation: {{t_end: 0.5, n_output: 51, integrator: rk, rk_steps: 10}}
"""

SLIDER_CRANK = """
name: names_slider_crank
planar: true
parameters: {{omega: 150.0}}
bodies:
  - name: {crank}
    rigid: {{mass: 0.038, com: [0.075, 0, 0], inertia: [0, 0, 7.4e-5], points: {{{tip}: [0.15, 0, 0]}}}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "omega*t"}}
  - name: {rod}
    beam: {{length: 0.30, E: 2.0e+11, rho: 7870, A: 2.8274e-5, I: 6.3617e-11, ends: pinned-free,
           planes: [y], modes: 2}}
    joint: {{type: revolute, parent: {crank}, at: {tip}, axis: [0, 0, 1]}}
  - name: {slider}
    rigid: {{mass: 0.033, inertia: [0, 0, 1.0e-6]}}
    joint: {{type: prismatic, parent: ground, axis: [1, 0, 0], q0: 0.45}}
loops:
  - {{name: {loop}, type: revolute, a: {{body: {rod}, point: tip}}, b: {{body: {slider}, point: origin}}}}
outputs:
  slider_x: {{kind: joint_coordinate, body: {slider}}}
  deflection: {{kind: chord_deflection, body: {rod}, point: mid, points: [root, tip], component: y}}
  crank_torque: {{kind: joint_reaction, body: {crank}}}
  energy: {{kind: energy}}
simulation: {{t_end: 0.01, n_output: 21, integrator: rk, rk_steps: 20}}
"""


def _q(**names):
    """The names as YAML strings (unquoted, ``NULL`` would be YAML's null)."""
    return {k: json.dumps(v) for k, v in names.items()}


def _run(text):
    sc = parse_scene(text, ".")
    prep = prepare(sc)
    b = build(prep)
    sim = sc.simulation
    res = simulate_scene(prep, b, Options("rk", sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps))
    return res, b


@pytest.fixture(scope="module")
def neutral_two_mass():
    return _run(TWO_MASS.format(**_q(body="dumbbell", a="a", b="b")))[0]


@pytest.mark.parametrize("body,a,b", [("param", "C_tip", "g_x"), ("loop_stabilization", "param", "int"),
                                      ("main", "NULL", "x"), ("x", "main", "param")])
def test_one_body_scene_with_odd_names_gives_the_same_results(neutral_two_mass, body, a, b):
    res, build_ = _run(TWO_MASS.format(**_q(body=body, a=a, b=b)))
    ref = neutral_two_mass
    assert res.layout.y == ref.layout.y and res.layout.x == ref.layout.x
    assert np.all(np.isfinite(res.y))
    np.testing.assert_allclose(res.y, ref.y, rtol=1e-12, atol=1e-14)
    names = build_.manifest.layout.p
    assert len(set(names)) == len(names)          # display names stay unique (point 'param' vs param.r_x)


@pytest.mark.parametrize("names", [dict(crank="param", tip="C_tip", rod="int", slider="x", loop="main"),
                                   dict(crank="NULL", tip="loop_stabilization", rod="g_x", slider="main",
                                        loop="int")])
def test_jointed_scene_with_odd_names_gives_the_same_results(names):
    ref = _run(SLIDER_CRANK.format(**_q(crank="crank", tip="tip", rod="rod", slider="slider", loop="pin")))[0]
    res = _run(SLIDER_CRANK.format(**_q(**names)))[0]
    assert res.layout.y == ref.layout.y
    assert np.all(np.isfinite(res.y))
    np.testing.assert_allclose(res.y, ref.y, rtol=1e-12, atol=1e-14)
