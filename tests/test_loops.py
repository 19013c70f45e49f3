"""Closed loops (loop-closure joints) and spherical joints, against independent references.

* rigid slider-crank: slider position against the closed-form kinematics, the driving torque
  against the energy method (tau = m'(theta) omega^2 / 2 with the generalized inertia m(theta)
  summed over the bodies from the closed-form kinematics, by finite differences);
* rigid four-bar: rocker angle against the loop equation solved by a scalar root finder;
* flexible slider-crank and four-bar: the energy balance closes with the work of the driving
  torque, and the constraint drift stays bounded over a long run;
* spherical joint: a spherical pendulum conserves energy and the vertical angular momentum, and
  started in a plane it follows the revolute pendulum.
"""

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson
from scipy.optimize import brentq

from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import SceneError, load_scene, parse_scene

OMEGA = 150.0
R_CRANK, L_ROD = 0.15, 0.30
M_CRANK, I_CRANK = 0.038, 7.4e-5         # crank: mass, inertia about its centre (at R/2)
M_ROD = 7870 * 2.8274e-5 * L_ROD
M_SLIDER = 0.033


def slider_crank(rod: str, t_end=0.05, n_output=2001, rtol=1e-9, extra="") -> str:
    return f"""
name: sc_test
planar: true
bodies:
  - name: crank
    rigid: {{mass: {M_CRANK}, com: [{R_CRANK / 2}, 0, 0], inertia: [0, 0, {I_CRANK}], points: {{tip: [{R_CRANK}, 0, 0]}}}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "{OMEGA}*t"}}
  - name: rod
    {rod}
    joint: {{type: revolute, parent: crank, at: tip, axis: [0, 0, 1]}}
  - name: slider
    rigid: {{mass: {M_SLIDER}, inertia: [0, 0, 1.0e-6]}}
    joint: {{type: prismatic, parent: ground, axis: [1, 0, 0], q0: 0.44}}
loops:
  - {{name: pin, type: revolute, a: {{body: rod, point: tip}}, b: {{body: slider, point: origin}}}}
outputs:
  slider_x: {{kind: joint_coordinate, body: slider}}
  crank_torque: {{kind: joint_reaction, body: crank}}
  drift: {{kind: constraint_drift}}
  energy: {{kind: energy}}
{extra}
simulation: {{t_end: {t_end}, n_output: {n_output}, integrator: idas, rtol: {rtol}, atol: 1.0e-12}}
"""


RIGID_ROD = (f"rigid: {{mass: {M_ROD}, com: [{L_ROD / 2}, 0, 0], inertia: [0, 0, {M_ROD * L_ROD**2 / 12}], "
             f"points: {{tip: [{L_ROD}, 0, 0]}}}}")
FLEX_ROD = ("beam: {length: 0.30, E: 2.0e+11, rho: 7870, A: 2.8274e-5, I: 6.3617e-11, ends: pinned-free, "
            "planes: [y], modes: 3}")


def run(text):
    prep = prepare(parse_scene(text, "."))
    return simulate_scene(prep, build(prep))


def col(res, name):
    return res.y[:, res.layout.y.index(name)]


def rigid_slider_crank_kinematics(th):
    """Positions of the centres of mass and the rod angle of the rigid slider-crank at crank angle th."""
    phi = -np.arcsin(R_CRANK * np.sin(th) / L_ROD)
    pin = R_CRANK * np.array([np.cos(th), np.sin(th)])
    rod_c = pin + 0.5 * L_ROD * np.array([np.cos(phi), np.sin(phi)])
    x_s = R_CRANK * np.cos(th) + np.sqrt(L_ROD**2 - (R_CRANK * np.sin(th))**2)
    return pin / 2, rod_c, phi, x_s


def generalized_inertia(th, h=1e-6):
    """m(theta) = sum of m |dr_c/dtheta|^2 + I (dphi/dtheta)^2, by central differences."""
    a, b = rigid_slider_crank_kinematics(th + h), rigid_slider_crank_kinematics(th - h)
    dcr, drod, dphi, dxs = ((np.asarray(x) - np.asarray(y)) / (2 * h) for x, y in zip(a, b))
    return (M_CRANK * dcr @ dcr + I_CRANK + M_ROD * drod @ drod + M_ROD * L_ROD**2 / 12 * dphi**2
            + M_SLIDER * dxs**2)


def test_rigid_slider_crank_against_closed_form():
    res = run(slider_crank(RIGID_ROD, t_end=0.05, n_output=101))
    th = OMEGA * res.t
    x_ref = np.array([rigid_slider_crank_kinematics(a)[3] for a in th])
    assert np.abs(col(res, "slider_x") - x_ref).max() < 5e-8     # integration error at rtol 1e-9
    h = 1e-4
    tau_ref = np.array([0.5 * (generalized_inertia(a + h) - generalized_inertia(a - h)) / (2 * h) * OMEGA**2
                        for a in th])
    tau = col(res, "crank_torque")
    assert np.abs(tau - tau_ref).max() < 1e-5 * np.abs(tau_ref).max()
    assert col(res, "drift").max() < 2e-8        # held at the level of the integration error


def energy_balance_error(res, omega):
    """max |E(t) - E(0) - W(t)| relative to max |E - E(0)|, W = integral of torque * omega."""
    t = res.t
    W = cumulative_simpson(col(res, "crank_torque") * omega, x=t, initial=0)
    dE = col(res, "energy") - col(res, "energy")[0]
    return np.abs(dE - W).max() / np.abs(dE).max()


def test_flexible_slider_crank_energy_balance_and_deflection():
    res = run(slider_crank(FLEX_ROD, t_end=0.05, n_output=4001, extra=
                           "  mid: {kind: chord_deflection, body: rod, point: mid, points: [root, tip], component: y}"))
    assert energy_balance_error(res, OMEGA) < 1e-6
    # the rod bends (by mm), and the slider follows the rigid kinematics to within that
    mid = np.abs(col(res, "mid")).max()
    assert 1e-4 < mid < 2e-2
    x_rigid = np.array([rigid_slider_crank_kinematics(a)[3] for a in OMEGA * res.t])
    assert np.abs(col(res, "slider_x") - x_rigid).max() < 5 * mid


@pytest.mark.slow
def test_flexible_slider_crank_drift_bounded_long_run():
    """The drift sits at the integrator's noise level (1e-10 ... 1e-9 m) with bumps that last about a
    second, so growth is judged between two halves of 48 crank turns each (a bump in the second
    half of a 48-turn run had failed the same check over 24-turn halves)."""
    res = run(slider_crank(FLEX_ROD, t_end=4.0, n_output=401, rtol=1e-7))
    drift = col(res, "drift")
    assert drift.max() < 1e-8
    # bounded: no growth from the first half of the run (48 crank turns) to the second
    half = len(drift) // 2
    assert drift[half:].max() < 3 * drift[:half].max()


def test_example_slider_crank_drift_and_outputs(examples_dir):
    prep = prepare(load_scene(examples_dir / "flexible_slider_crank.yaml"))
    res = simulate_scene(prep, build(prep))
    assert set(("slider_x", "rod_midspan_deflection", "constraint_drift")) <= set(res.layout.y)
    assert col(res, "constraint_drift").max() < 1e-9
    x = col(res, "slider_x")
    assert abs(x.max() - 0.45) < 2e-3 and abs(x.min() - 0.15) < 2e-3


FOUR_BAR = dict(a=0.15, b=0.45, c=0.35, d=0.5)


def four_bar(coupler: str, t_end=0.5, n_output=501) -> str:
    a, b, c, d = (FOUR_BAR[k] for k in "abcd")
    return f"""
name: fb_test
planar: true
bodies:
  - name: crank
    rigid: {{mass: 0.05, com: [{a / 2}, 0, 0], inertia: [0, 0, 9.4e-5], points: {{tip: [{a}, 0, 0]}}}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "1.0 + 20*t"}}
  - name: coupler
    {coupler}
    joint: {{type: revolute, parent: crank, at: tip, axis: [0, 0, 1], q0: -0.9}}
  - name: rocker
    rigid: {{mass: 0.1, com: [{c / 2}, 0, 0], inertia: [0, 0, 1.02e-3], points: {{tip: [{c}, 0, 0]}}}}
    joint: {{type: revolute, parent: ground, at: [{d}, 0, 0], axis: [0, 0, 1], q0: 1.9}}
loops:
  - {{name: pin, type: revolute, a: {{body: coupler, point: tip}}, b: {{body: rocker, point: tip}}}}
outputs:
  rocker: {{kind: joint_coordinate, body: rocker}}
  crank_torque: {{kind: joint_reaction, body: crank}}
  drift: {{kind: constraint_drift}}
  energy: {{kind: energy}}
simulation: {{t_end: {t_end}, n_output: {n_output}, integrator: idas, rtol: 1.0e-9, atol: 1.0e-12}}
"""


def rocker_angle(th2, guess):
    a, b, c, d = (FOUR_BAR[k] for k in "abcd")

    def gap(th4):
        B = np.array([d + c * np.cos(th4), c * np.sin(th4)])
        A = a * np.array([np.cos(th2), np.sin(th2)])
        return np.linalg.norm(B - A) - b
    return brentq(gap, guess - 0.5, guess + 0.4)


def test_rigid_four_bar_against_loop_equation():
    coupler = "rigid: {mass: 0.08, com: [0.225, 0, 0], inertia: [0, 0, 1.35e-3], points: {tip: [0.45, 0, 0]}}"
    res = run(four_bar(coupler, t_end=0.3, n_output=61))
    th4 = col(res, "rocker")
    ref = [rocker_angle(1.0 + 20 * t, g) for t, g in zip(res.t, th4)]
    assert np.abs(th4 - ref).max() < 1e-8


def test_flexible_four_bar_energy_balance_and_drift():
    coupler = ("beam: {length: 0.45, E: 7.0e+10, rho: 2700, A: 6.4e-5, I: 3.4133e-10, ends: pinned-free, "
               "planes: [y], modes: 3}")
    res = run(four_bar(coupler, t_end=0.5, n_output=4001))
    assert energy_balance_error(res, 20.0) < 1e-6
    assert col(res, "drift").max() < 1e-9


SPHERICAL = """
name: sph
gravity: [0, 0, -9.81]
bodies:
  - name: bob
    rigid: {{mass: 1.0, com: [0, 0, -1.0], inertia: [0.01, 0.01, 0.004]}}
    joint: {{type: {joint}, parent: ground, axis: [0, 1, 0], {init}}}
outputs:
  energy: {{kind: energy}}
  Hz: {{kind: angular_momentum, component: z}}
  x: {{kind: position, point: com, component: x}}
  y: {{kind: position, point: com, component: y}}
simulation: {{t_end: 3.0, n_output: 61, integrator: idas, rtol: 1.0e-10, atol: 1.0e-12}}
"""


def test_spherical_pendulum_conserves_energy_and_vertical_momentum():
    init = "quaternion: [0.9659258, 0.2588190, 0, 0], omega0: [0, 0.8, 1.5]"   # tilted 30 deg, spinning
    res = run(SPHERICAL.format(joint="spherical", init=init))
    E, Hz = col(res, "energy"), col(res, "Hz")
    assert np.abs(E - E[0]).max() < 1e-8 * abs(E).max()
    assert np.abs(Hz - Hz[0]).max() < 1e-8 and abs(Hz[0]) > 1e-3
    assert np.abs(col(res, "x")).max() > 0.1 and np.abs(col(res, "y")).max() > 0.1   # it swings in 3-D


def test_spherical_joint_in_a_plane_follows_the_revolute_pendulum():
    sph = run(SPHERICAL.format(joint="spherical", init="omega0: [0, 2.0, 0]"))
    rev = run(SPHERICAL.format(joint="revolute", init="u0: 2.0"))
    assert np.abs(col(sph, "x") - col(rev, "x")).max() < 1e-8
    assert np.abs(col(sph, "x")).max() > 0.3


@pytest.mark.parametrize("edit, message", [
    (("point: tip}, b:", "point: nowhere}, b:"), "loops[0].a.point: unknown point 'nowhere' of body rod"),
    (("b: {body: slider", "b: {body: rod"), "loops[0].b.body: must differ from a.body"),
    (("type: revolute, a:", "type: weld, a:"), "loops[0].type: must be one of revolute, spherical"),
    (("axis: [1, 0, 0], q0: 0.44", "at: [0, 1.0, 0], axis: [1, 0, 0]"), "loops: cannot close the loops"),
])
def test_bad_loops_are_rejected_with_the_field(edit, message):
    text = slider_crank(RIGID_ROD).replace(*edit)
    with pytest.raises(SceneError) as e:
        run(text)
    assert message in str(e.value)


def test_constraint_drift_needs_loops():
    text = slider_crank(RIGID_ROD).replace("loops:\n  - {name: pin, type: revolute, a: {body: rod, point: tip}, "
                                           "b: {body: slider, point: origin}}\n", "")
    with pytest.raises(SceneError, match="constraint_drift needs loop-closure joints"):
        parse_scene(text, ".")


def test_torque_driven_spherical_joint_follows_eulers_equations():
    """A rigid body on a spherical joint at its centre of mass, spinning about z and driven by a torque
    (body components) about x: its body-frame angular velocity follows Euler's equations
    I w' + w x I w = tau, integrated by scipy."""
    from scipy.integrate import solve_ivp
    I = np.array([0.4, 0.6, 0.9])
    text = """
name: sph_torque
bodies:
  - name: top
    rigid: {mass: 2.0, inertia: [0.4, 0.6, 0.9]}
    joint: {type: spherical, parent: ground, drive: force, value: ["0.3*cos(2*t)", "0", "0.1"],
            omega0: [0.2, 0.0, 3.0]}
outputs:
  wx: {kind: angular_velocity, component: x}
  wy: {kind: angular_velocity, component: y}
  wz: {kind: angular_velocity, component: z}
simulation: {t_end: 3.0, n_output: 61, integrator: idas, rtol: 1.0e-10, atol: 1.0e-12}
"""
    res = run(text)

    def euler(t, w):
        tau = np.array([0.3 * np.cos(2 * t), 0.0, 0.1])
        return (tau - np.cross(w, I * w)) / I
    ref = solve_ivp(euler, (0, 3.0), [0.2, 0.0, 3.0], t_eval=res.t, rtol=1e-11, atol=1e-12).y.T
    got = np.column_stack([col(res, k) for k in ("wx", "wy", "wz")])
    assert np.abs(got - ref).max() < 1e-7
    assert np.ptp(got[:, 1]) > 0.1          # the torque about x tilts the spin: w_y really moves


def test_spherical_joints_cannot_be_prescribed():
    bad = """
name: sph_bad
bodies:
  - name: b
    rigid: {mass: 1.0, inertia: [1, 1, 1]}
    joint: {type: spherical, parent: ground, drive: prescribed, value: "t"}
"""
    with pytest.raises(SceneError, match=r"bodies\[0\].joint.drive: a spherical joint is free or driven by a torque"):
        parse_scene(bad, ".")
