"""Prismatic drives, ``hold``, spherical loop closures and ``loop_stabilization`` against closed forms
or a second formulation of the same mechanism."""

from dataclasses import replace

import numpy as np
import pytest

from symflex.pipeline import build, parameter_vector, prepare
from symflex.run import consistent_x0, load_model, simulate_scene
from symflex.scene import parse_scene

G = 9.81


def test_prismatic_force_and_prescribed_drives():
    """Two rigid carts on prismatic joints along a = (1, 1, 0)/sqrt 2 under gravity -g e_y:
    * force drive F: m q'' = F + m g.a, so q = q0 + u0 t + (F/m - g/sqrt 2) t^2 / 2;
    * prescribed q = A sin(w t): the joint force that imposes it is m q'' - m g.a
      = -m A w^2 sin(w t) + m g / sqrt 2."""
    m1, m2, F, A, w = 2.0, 0.5, 30.0, 0.2, 3.0
    text = f"""
name: carts
planar: true
gravity: [0, -{G}, 0]
bodies:
  - name: pushed
    rigid: {{mass: {m1}, inertia: [0, 0, 0.1]}}
    joint: {{type: prismatic, parent: ground, axis: [1, 1, 0], drive: force, value: "{F}", q0: 0.1, u0: -0.5}}
  - name: driven
    rigid: {{mass: {m2}, inertia: [0, 0, 0.1]}}
    joint: {{type: prismatic, parent: ground, at: [0, 1, 0], axis: [1, 1, 0], drive: prescribed,
            value: "{A}*sin({w}*t)"}}
outputs:
  q1: {{kind: joint_coordinate, body: pushed}}
  u1: {{kind: joint_rate, body: pushed}}
  q2: {{kind: joint_coordinate, body: driven}}
  f2: {{kind: joint_reaction, body: driven}}
  y1: {{kind: position, body: pushed, point: origin, component: y}}
simulation: {{t_end: 2.0, n_output: 41, rtol: 1.0e-10, atol: 1.0e-12}}
"""
    prep = prepare(parse_scene(text, "."))
    r = simulate_scene(prep, build(prep))
    t = r.t
    acc = F / m1 - G / np.sqrt(2)
    np.testing.assert_allclose(r.output("q1"), 0.1 - 0.5 * t + 0.5 * acc * t ** 2, rtol=0, atol=1e-8)
    np.testing.assert_allclose(r.output("u1"), -0.5 + acc * t, rtol=0, atol=1e-8)
    np.testing.assert_allclose(r.output("y1"), r.output("q1") / np.sqrt(2), rtol=0, atol=1e-12)  # on the axis
    np.testing.assert_allclose(r.output("q2"), A * np.sin(w * t), rtol=0, atol=1e-12)
    ref = -m2 * A * w ** 2 * np.sin(w * t) + m2 * G / np.sqrt(2)
    np.testing.assert_allclose(r.output("f2"), ref, rtol=0, atol=1e-8 * np.abs(ref).max())


R_CRANK, L_ROD = 0.15, 0.30


def crank_slider(hold: str) -> str:
    return f"""
name: hold_crank
planar: true
bodies:
  - name: crank
    rigid: {{mass: 0.04, com: [{R_CRANK / 2}, 0, 0], inertia: [0, 0, 1.0e-4], points: {{tip: [{R_CRANK}, 0, 0]}}}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], q0: 0.7, u0: 5.0{hold}}}
  - name: rod
    rigid: {{mass: 0.07, com: [{L_ROD / 2}, 0, 0], inertia: [0, 0, 5.0e-4], points: {{tip: [{L_ROD}, 0, 0]}}}}
    joint: {{type: revolute, parent: crank, at: tip, axis: [0, 0, 1], q0: -0.9}}
  - name: slider
    rigid: {{mass: 0.03, inertia: [0, 0, 1.0e-6]}}
    joint: {{type: prismatic, parent: ground, axis: [1, 0, 0], q0: 0.40}}
loops:
  - {{name: pin, type: revolute, a: {{body: rod, point: tip}}, b: {{body: slider, point: origin}}}}
outputs:
  theta: {{kind: joint_coordinate, body: crank}}
  omega: {{kind: joint_rate, body: crank}}
  x: {{kind: joint_coordinate, body: slider}}
  xdot: {{kind: joint_rate, body: slider}}
  drift: {{kind: constraint_drift}}
simulation: {{t_end: 0.01, n_output: 3, rtol: 1.0e-10, atol: 1.0e-12}}
"""


@pytest.mark.slow   # builds of their own (5 to 9 s)
def test_hold_keeps_the_crank_state_and_fits_the_slider_to_the_closed_form():
    """The initial state is fitted to the loop: with hold the crank keeps q0 = 0.7, u0 = 5 exactly and
    the slider takes the closed-form position x = r cos th + sqrt(l^2 - r^2 sin^2 th) and rate
    x' = -r sin th (1 + r cos th / sqrt(l^2 - r^2 sin^2 th)) th'; without hold the crank moves too."""
    th, om = 0.7, 5.0
    root = np.sqrt(L_ROD ** 2 - (R_CRANK * np.sin(th)) ** 2)
    x_ref = R_CRANK * np.cos(th) + root
    xdot_ref = -R_CRANK * np.sin(th) * (1 + R_CRANK * np.cos(th) / root) * om
    held = prepare(parse_scene(crank_slider(", hold: true"), "."))
    model = load_model(build(held))
    y0 = {nm: v for nm, v in zip(model.layout.y, simulate_scene(held, build(held)).y[0])}
    assert y0["theta"] == 0.7 and y0["omega"] == 5.0
    assert y0["x"] == pytest.approx(x_ref, abs=1e-10) and y0["xdot"] == pytest.approx(xdot_ref, abs=1e-9)
    assert y0["drift"] < 1e-12
    free = prepare(parse_scene(crank_slider(""), "."))
    y0f = dict(zip(model.layout.y, simulate_scene(free, build(free)).y[0]))
    assert abs(y0f["theta"] - 0.7) > 1e-3 and y0f["drift"] < 1e-12      # the fit moved the crank as well


SPH = """
name: sph_{kind}
gravity: [0, 0, -9.81]
bodies:
  - name: bob
    rigid: {{mass: 1.0, com: [0, 0, -1.0], inertia: [0.01, 0.01, 0.004]}}
    joint: {joint}
{loops}
initial: {{quaternion: [0.9659258, 0.2588190, 0, 0], angular_velocity: {omega}}}
outputs:
  x: {{kind: position, point: com, component: x}}
  y: {{kind: position, point: com, component: y}}
  z: {{kind: position, point: com, component: z}}
  drift: {{kind: {drift}}}
simulation: {{t_end: 3.0, n_output: 61, integrator: idas, rtol: 1.0e-10, atol: 1.0e-12}}
"""
# The spherical joint's omega0 has components in the joint's rotating frame, which the joint's fixed
# `quaternion` (30 deg about x) turns into the body frame; the free body's angular_velocity has body
# components: the same angular velocity is A^T (0, 0.8, 1.5) there.
_C, _S = float(np.cos(np.pi / 6)), float(np.sin(np.pi / 6))
OMEGA_BODY = [0.0, _C * 0.8 + _S * 1.5, -_S * 0.8 + _C * 1.5]
SPH_LOOP = SPH.format(kind="loop", joint="{type: free}", drift="constraint_drift", omega=OMEGA_BODY, loops=(
    "loops:\n  - {name: pivot, type: spherical, a: {body: bob, point: origin}, "
    "b: {body: ground, point: [0, 0, 0]}}"))
SPH_TREE = SPH.format(kind="tree", drift="quaternion_drift", loops="", omega="[0, 0, 0]",
                      joint="{type: spherical, parent: ground, quaternion: [0.9659258, 0.2588190, 0, 0], "
                            "omega0: [0, 0.8, 1.5]}")


@pytest.fixture(scope="module")
def sph_loop():
    prep = prepare(parse_scene(SPH_LOOP, "."))
    return prep, build(prep)


@pytest.mark.slow   # builds of their own (5 to 9 s)
def test_spherical_loop_closure_is_the_spherical_joint(sph_loop):
    """A free body held at its origin by a spherical loop joint to the ground is the spherical pendulum:
    the same motion as the body on a spherical joint (a tree, no constraint), tilted 30 deg, spinning."""
    loop = simulate_scene(*sph_loop)
    prep = prepare(parse_scene(SPH_TREE, "."))
    tree = simulate_scene(prep, build(prep))
    for c in "xyz":
        np.testing.assert_allclose(loop.output(c), tree.output(c), rtol=0, atol=1e-7)
    assert np.abs(loop.output("x")).max() > 0.1 and np.abs(loop.output("y")).max() > 0.1
    assert loop.output("drift").max() < 1e-9


@pytest.mark.parametrize("a", [20.0, 5.0])
def test_loop_stabilization_returns_a_violated_loop_at_the_baumgarte_rate(sph_loop, a):
    """Started with the pivot off by phi0 (the body at rest, so phi' = 0), the integrator enforces
    phi'' + 2 a phi' + a^2 phi = 0: |phi(t)| = |phi0| (1 + a t) exp(-a t) (critically damped)."""
    prep, b = sph_loop
    prep = replace(prep, scene=replace(prep.scene, loop_stabilization=a))
    model = load_model(b)
    x0 = consistent_x0(prep, model, parameter_vector(prep, model.layout))
    names = list(model.layout.x)
    phi0 = np.array([1e-3, -2e-3, 5e-4])
    x0[[names.index(f"bob.{k}") for k in ("R_x", "R_y", "R_z")]] = phi0
    x0[[names.index(f"bob.quat_{k}") for k in "wxyz"]] = [1.0, 0.0, 0.0, 0.0]
    x0[[names.index(f"bob.{k}_{c}") for k in ("v", "omega") for c in "xyz"]] = 0.0
    r = simulate_scene(prep, b, x0=x0)
    ref = np.linalg.norm(phi0) * (1 + a * r.t) * np.exp(-a * r.t)
    np.testing.assert_allclose(r.output("drift"), ref, rtol=0, atol=1e-8 * np.linalg.norm(phi0))
