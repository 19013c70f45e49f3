"""Bodies joined by joints, against independent references.

* rigid planar 2- and 3-link chains against sympy.physics.mechanics' KanesMethod,
  derived inside the test and integrated with scipy;
* a prescribed joint's reaction torque against the analytic pendulum torque;
* a free (undriven) chain of flexible beams under gravity conserves energy, a
  free-floating root with a jointed appendage conserves energy and momenta.
"""

import numpy as np
import pytest
import sympy as sp
import sympy.physics.mechanics as me
from scipy.integrate import solve_ivp

from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene

G = 9.81
LINKS = [  # mass, com x, inertia about com, length
    (1.0, 0.5, 0.09, 1.0),
    (0.6, 0.35, 0.03, 0.8),
    (0.4, 0.3, 0.015, 0.6),
]
Q0 = [0.4, -0.3, 0.6]
U0 = [0.0, 0.8, -0.5]


def chain_scene(n):
    lines = ["name: chain%d" % n, "planar: true", f"gravity: [0, {-G}, 0]", "bodies:"]
    for i in range(n):
        m, c, I, L = LINKS[i]
        parent = "ground" if i == 0 else f"l{i}"
        at = "[0, 0, 0]" if i == 0 else "end"
        lines += [f"  - name: l{i+1}",
                  f"    rigid: {{mass: {m}, com: [{c}, 0, 0], inertia: [0, 0, {I}], points: {{end: [{L}, 0, 0]}}}}",
                  f"    joint: {{type: revolute, parent: {parent}, at: {at}, axis: [0, 0, 1], q0: {Q0[i]}, u0: {U0[i]}}}"]
    lines.append("outputs:")
    lines += [f"  q{i+1}: {{kind: joint_coordinate, body: l{i+1}}}" for i in range(n)]
    lines += ["  energy: {kind: energy}",
              "simulation: {t_end: 4.0, n_output: 81, integrator: idas, rtol: 1.0e-11, atol: 1.0e-13}"]
    return parse_scene("\n".join(lines) + "\n", ".")


def kane_reference(n, t_eval):
    q = me.dynamicsymbols(f"q1:{n+1}")
    u = me.dynamicsymbols(f"u1:{n+1}")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    frames, bodies, loads = [N], [], []
    joint = O
    for i in range(n):
        m, c, I, L = LINKS[i]
        A = me.ReferenceFrame(f"A{i}")
        A.orient_axis(frames[-1], frames[-1].z, q[i])
        A.set_ang_vel(frames[-1], u[i] * frames[-1].z)
        cm = joint.locatenew(f"C{i}", c * A.x)
        cm.v2pt_theory(joint, N, A)
        body = me.RigidBody(f"B{i}", cm, A, m, (me.inertia(A, 0, 0, I), cm))
        bodies.append(body)
        loads.append((cm, -m * G * N.y))
        nxt = joint.locatenew(f"J{i}", L * A.x)
        nxt.v2pt_theory(joint, N, A)
        joint = nxt
        frames.append(A)
    kane = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=[qi.diff() - ui for qi, ui in zip(q, u)])
    kane.kanes_equations(bodies, loads)
    Mf = sp.lambdify([q + u], kane.mass_matrix_full)
    ff = sp.lambdify([q + u], kane.forcing_full)

    def rhs(t, y):
        return np.linalg.solve(np.array(Mf(y), dtype=float), np.array(ff(y), dtype=float).ravel())

    sol = solve_ivp(rhs, (0, t_eval[-1]), Q0[:n] + U0[:n], t_eval=t_eval, method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[:n].T


@pytest.mark.parametrize("n", [2, 3])
def test_rigid_chain_matches_kanes_method(n):
    sc = chain_scene(n)
    prep = prepare(sc)
    res = simulate_scene(prep, build(prep))
    ref = kane_reference(n, res.t)
    # symflex's joint coordinates are relative angles, as in the Kane model
    got = np.column_stack([res.output(f"q{i+1}") for i in range(n)])
    err = np.abs(got - ref).max()
    assert err < 1e-6, err
    e = res.output("energy")
    assert np.ptp(e) < 1e-8 * np.abs(e).max()


def test_prescribed_joint_reaction_is_the_pendulum_torque():
    m, c, I = 2.0, 0.4, 0.05
    text = f"""
name: driven
planar: true
gravity: [0, {-G}, 0]
parameters: {{a: 0.7, w: 2.0}}
bodies:
  - name: arm
    rigid: {{mass: {m}, com: [{c}, 0, 0], inertia: [0, 0, {I}]}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "a*sin(w*t)"}}
outputs:
  torque: {{kind: joint_reaction, body: arm}}
  angle: {{kind: joint_coordinate, body: arm}}
simulation: {{t_end: 3.0, n_output: 31}}
"""
    prep = prepare(parse_scene(text, "."))
    res = simulate_scene(prep, build(prep))
    th = 0.7 * np.sin(2.0 * res.t)
    thdd = -0.7 * 4.0 * np.sin(2.0 * res.t)
    expected = (I + m * c * c) * thdd + m * G * c * np.cos(th)
    np.testing.assert_allclose(res.output("angle"), th, atol=1e-12)
    np.testing.assert_allclose(res.output("torque"), expected, rtol=1e-9, atol=1e-9)


FLEX_CHAIN = """
name: flexchain
planar: true
gravity: [0, -9.81, 0]
bodies:
  - name: b1
    beam: {length: 1.0, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 2.0e-9, ends: clamped-free, planes: [y], modes: 2}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], q0: 0.2}
    initial_modes: [0.01, 0.0]
  - name: b2
    beam: {length: 0.8, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 2.0e-9, ends: clamped-free, planes: [y], modes: 2}
    joint: {type: revolute, parent: b1, at: tip, axis: [0, 0, 1], q0: -0.5, u0: 1.0}
outputs:
  energy: {kind: energy}
  T: {kind: kinetic_energy}
  q2: {kind: joint_coordinate, body: b2}
  tip_y: {kind: position, body: b2, point: tip, component: y}
  defl: {kind: deflection, body: b1, point: tip, component: y}
simulation: {t_end: 2.0, n_output: 201, integrator: adams, rtol: 1.0e-10, atol: 1.0e-12}
"""


def test_free_flexible_chain_conserves_energy():
    prep = prepare(parse_scene(FLEX_CHAIN, "."))
    res = simulate_scene(prep, build(prep))
    e = res.output("energy")
    # The energy's level depends on the datum of the gravity potential, so |E| is no scale; the energy
    # the motion moves between its kinetic and potential forms is: max T. The target is the conservation
    # target of tests/test_conservation.py, 1e-8 relative at rtol 1e-10 (measured 4.2e-9).
    scale = res.output("T").max()
    assert scale > 1.0
    assert np.ptp(e) < 1e-8 * scale, np.ptp(e) / scale
    assert np.ptp(res.output("defl")) > 1e-4        # the first link really vibrates
    assert np.ptp(res.output("q2")) > 0.1


def test_free_root_with_appendage_conserves_momenta():
    text = """
name: sat
bodies:
  - name: hub
    rigid: {mass: 10.0, inertia: [1.0, 1.2, 1.5], points: {mount: [0.5, 0, 0]}}
    joint: {type: free}
  - name: panel
    beam: {length: 2.0, E: 7.0e+10, rho: 2700, A: 1.0e-4, Iy: 2.0e-9, Iz: 3.0e-9, ends: clamped-free,
           planes: [y, z], modes: 2}
    joint: {type: revolute, parent: hub, at: mount, axis: [0, 1, 0], u0: 0.3}
    initial_modes: [0.01, 0.0, 0.005, 0.0]
initial: {angular_velocity: [0.1, 0.2, 0.3], velocity: [0.05, 0, 0]}
outputs:
  E: {kind: energy}
  Px: {kind: linear_momentum, component: x}
  Py: {kind: linear_momentum, component: y}
  Hx: {kind: angular_momentum, component: x}
  Hy: {kind: angular_momentum, component: y}
  Hz: {kind: angular_momentum, component: z}
simulation: {t_end: 2.0, n_output: 101, integrator: adams, rtol: 1.0e-10, atol: 1.0e-12}
"""
    prep = prepare(parse_scene(text, "."))
    res = simulate_scene(prep, build(prep))
    for nm in ("E", "Px", "Py", "Hx", "Hy", "Hz"):
        y = res.output(nm)
        scale = max(np.abs(res.y).max(), 1e-12)
        assert np.ptp(y) < 1e-8 * scale, (nm, np.ptp(y))


def test_clamped_modes_with_tip_mass_match_the_characteristic_equation():
    """Cantilever with tip mass M_t (ratio r = M_t / rho A L): 1 + cos b cosh b + r b (cos b sinh b - sin b cosh b) = 0."""
    from scipy.optimize import brentq

    from symflex.bodies.beam import beam_body
    for r in (0.5, 2.0):
        b = beam_body("b", length=1.0, E=1.0, rho=1.0, A=1.0, Iy=1.0, ends="clamped-free", planes=["y"],
                      n_modes=3, tip_mass=r)

        def g(x):
            return 1 / np.cosh(x) + np.cos(x) + r * x * (np.cos(x) * np.tanh(x) - np.sin(x))
        xs = np.linspace(0.01, 12, 6000)
        v = g(xs)
        roots = np.array([brentq(g, xs[i], xs[i + 1]) for i in range(len(xs) - 1) if v[i] * v[i + 1] < 0][:3])
        rel = np.abs(2 * np.pi * b.frequencies_hz - roots**2) / roots**2
        assert np.all(rel < [1e-5, 5e-4, 2e-3]), rel   # Ritz: from above, slower for higher modes


@pytest.mark.parametrize("stiffening", ["", "geometric_stiffening: true, stiffening_order: 4, "])
def test_two_link_arm_energy_balance_closes_with_the_joint_torque(stiffening):
    """Also with fourth-order stiffened links (their modes computed under the tip loads): jointed bodies
    with the fourth-order invariants keep the energy balance."""
    from pathlib import Path
    from symflex.scene import parse_scene
    path = Path(__file__).resolve().parent.parent / "examples" / "two_link_arm.yaml"
    text = path.read_text().replace("modes: 2, tip_mass", f"modes: 2, {stiffening}tip_mass")
    if stiffening:
        text = text.replace("name: two_link_arm", "name: two_link_arm_fourth")
    prep = prepare(parse_scene(text, path.parent))
    assert prep.parts[1].structure.fourth_order == bool(stiffening)
    res = simulate_scene(prep, build(prep))
    t, e, th1 = res.t, res.output("energy"), res.output("theta1")
    i05, i1 = np.argmin(abs(t - 0.5)), np.argmin(abs(t - 1.0))
    work = 0.2 * (th1[i05] - th1[0]) - 0.2 * (th1[i1] - th1[i05])   # piecewise-constant torque: exact
    assert e[i1] == pytest.approx(work, rel=1e-6)
    after = e[t >= 1.0]
    assert np.ptp(after) < 1e-6 * after.max()              # no torque after 1 s: conserved
    assert np.ptp(res.output("theta2")) > 0.05             # the elbow swings, driven through the links


FLAP = """
name: flap_tip
parameters: {{Om: {Om}}}
bodies:
  - name: hub
    rigid: {{mass: 1.0, inertia: [1, 1, 1]}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "Om*t"}}
  - name: beam
    beam: {{length: 8.0, E: 6.8952e+10, rho: 2766.67, A: 7.2968e-5, I: 8.2189e-9, ends: clamped-free,
           planes: [z], modes: 1, geometric_stiffening: true}}
    joint: {{type: fixed, parent: hub, at: origin}}
  - name: tipmass
    rigid: {{mass: {M}, inertia: [1.0e-6, 1.0e-6, 1.0e-6]}}
    joint: {{type: fixed, parent: beam, at: tip}}
outputs:
  w: {{kind: modal, body: beam, mode: 1}}
simulation: {{t_end: 1.0}}
analysis: {{time: 1.0, frequencies: 1}}
"""


@pytest.mark.parametrize("M", [0.0, 0.5])
def test_a_tip_body_tensions_the_spinning_link(M):
    """The flapwise frequency of a spinning cantilever carrying a rigid tip body (a separate body on a
    fixed joint) against the one-mode Rayleigh quotient with the centrifugal tension
    T(x) = Omega^2 (rho A (L^2 - x^2)/2 + M L): the tip body's share M Omega^2 L reaches the link only
    through the foreshortening of the joint point (second-order shapes at joints)."""
    from symflex.linearize import linear_modes
    E, I, rho, A, L, Om = 6.8952e10, 8.2189e-9, 2766.67, 7.2968e-5, 8.0, 3.0
    M_eff = M if M > 0 else 1e-9      # a rigid body needs mass; 1e-9 kg is no tip body
    prep = prepare(parse_scene(FLAP.format(Om=Om, M=M_eff), "."))
    f = linear_modes(prep, build(prep)).frequencies_hz[0]
    bL = 1.8751040687119611
    b = bL / L
    s = (np.cosh(bL) + np.cos(bL)) / (np.sinh(bL) + np.sin(bL))
    x = np.linspace(0.0, L, 200001)
    phi = np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x))
    d1 = b * (np.sinh(b * x) + np.sin(b * x) - s * (np.cosh(b * x) - np.cos(b * x)))
    d2 = b * b * (np.cosh(b * x) + np.cos(b * x) - s * (np.sinh(b * x) + np.sin(b * x)))
    K = E * I * np.trapezoid(d2**2, x)
    Mq = rho * A * np.trapezoid(phi**2, x) + M_eff * phi[-1]**2
    G = np.trapezoid((rho * A * (L * L - x * x) / 2 + M_eff * L) * d1**2, x)
    f_ref = np.sqrt((K + Om**2 * G) / Mq) / (2 * np.pi)
    assert abs(f - f_ref) < 1e-6 * f_ref, (f, f_ref)


def test_spacecraft_slew_momentum_is_the_torque_impulse(examples_dir):
    """examples/spacecraft_appendages.yaml: after the torque pulse (20 sin^2(pi t/10) N m for 10 s) the
    angular momentum is its impulse, 100 N m s, and the energy is close to the rigid coasting energy
    H^2 / (2 I_z) with I_z of the bus and the two booms (the rest is the booms' ringing)."""
    from symflex.scene import load_scene
    prep = prepare(load_scene(examples_dir / "spacecraft_appendages.yaml"))
    res = simulate_scene(prep, build(prep))
    late = res.t >= 10.0
    assert np.abs(res.output("angular_momentum_z")[late] - 100.0).max() < 1e-6
    m = 2700 * 4.0e-4 * 6.0
    I_boom = m / 6.0 * (7.0**3 - 1.0) / 3 + 2700 * 6.0 * 2.0e-7   # about z: axis from r = 1 to 7 m, section rho L Iz
    E_rigid = 100.0**2 / (2 * (350.0 + 2 * I_boom))
    E = res.output("energy")[late]
    assert np.all(E >= E_rigid * (1 - 1e-9)) and np.all(E < E_rigid * 1.001)
    assert np.ptp(E) < 1e-7 * E_rigid                                            # coasting: conserved
    assert np.abs(res.output("left_tip_lag")).max() > 1e-3                       # the booms do lag
    assert np.abs(res.output("left_tip_lag") - res.output("right_tip_lag")).max() < 1e-9   # symmetric


PEND_FRAME = """
name: pend_{frame}
gravity: [0, -9.81, 0]
bodies:
  - name: beam
    beam: {{length: 1.0, E: 7.0e+10, rho: 2700.0, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y], modes: 2}}
    frame: {frame}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], q0: 0.5}}
planar: true
outputs:
  angle: {{kind: joint_coordinate, body: beam}}
simulation: {{t_end: 1.0}}
"""

FREE_CHAIN_FRAME = """
name: free_chain_{frame}
bodies:
  - name: beam
    beam: {{length: 2.0, E: 7.0e+10, rho: 2700.0, A: 1.0e-4, I: 1.0e-9, ends: free-free, planes: [y, z], modes: 2,
           points: {{end: 2.0}}}}
    frame: {frame}
    initial_modes: [0.01, 0.0, 0.0, 0.0]
    joint: {{type: free, parent: ground}}
  - name: tip
    rigid: {{mass: 0.2, inertia: [1.0e-4, 1.0e-4, 1.0e-4]}}
    joint: {{type: fixed, parent: beam, at: end}}
initial: {{velocity: [0.1, 0, 0], angular_velocity: [0.2, 0, 1.5]}}
outputs:
  energy: {{kind: energy}}
  H_x: {{kind: angular_momentum, component: x}}
  H_z: {{kind: angular_momentum, component: z}}
simulation: {{t_end: 2.0, n_output: 201, rtol: 1.0e-10, atol: 1.0e-12}}
"""


def _pendulum(frame):
    from symflex.scene import parse_scene
    text = PEND_FRAME.format(frame=frame).replace("simulation: {t_end: 1.0}", (
        "  energy: {kind: energy}\nsimulation: {t_end: 2.0, n_output: 201, rtol: 1.0e-10, atol: 1.0e-12}"))
    prep = prepare(parse_scene(text))
    return simulate_scene(prep, build(prep))


def test_a_jointed_body_in_another_frame_hangs_by_its_root_point():
    """A revolute joint holds the beam by its root material point whatever the frame: in the centroidal
    frame (the same modes, the origin at the centroid) the flexible pendulum swings exactly as in the
    attached frame; in the Buckens frame (other shape functions) it conserves energy and stays close."""
    att = _pendulum("attached")
    cen = _pendulum("centroidal")
    np.testing.assert_allclose(cen.output("angle"), att.output("angle"), rtol=0, atol=1e-9)
    assert np.ptp(att.output("angle")) > 3.0                       # it swings through
    buck = _pendulum("buckens")
    E = buck.output("energy")
    assert np.abs(E - E[0]).max() < 1e-8 * np.abs(E).max()
    assert np.abs(buck.output("angle") - att.output("angle")).max() < 1e-3   # measured 2.5e-4 rad


def test_tisserand_pendulum_is_the_buckens_pendulum():
    """A jointed beam in the Tisserand frame (rotation fields appended, h = Gamma(eta) etadot = 0 held by
    multipliers, rotation-mode rates projected at t = 0) against the Buckens frame (rigid-orthogonal modes,
    no constraint): for modes in one direction G = 0 and the two conditions coincide, so the two
    formulations must give one motion (measured 3.5e-11 rad); energy is conserved."""
    tis = _pendulum("tisserand")
    buck = _pendulum("buckens")
    np.testing.assert_allclose(tis.output("angle"), buck.output("angle"), rtol=0, atol=1e-8)
    E = tis.output("energy")
    assert np.abs(E - E[0]).max() < 1e-8 * np.abs(E).max()
    assert "beam.lambda_z" in tis.layout.z                         # the multiplier of the z condition
    assert len(tis.layout.x) == len(buck.layout.x) + 2             # and the rotation mode (eta, etadot)


def test_a_body_without_a_root_point_needs_the_attached_frame():
    from symflex.scene import parse_scene
    from symflex.validate import SceneError
    text = """
name: lumped_pend
gravity: [0, -9.81, 0]
bodies:
  - name: cloud
    lumped: {masses: [1.0, 1.0, 1.0], positions: [[0, 0], [0.5, 0], [1.0, 0.1]],
             springs: [[0, 1, 1000.0], [1, 2, 1000.0], [0, 2, 1000.0]], modes: 1}
    frame: centroidal
    joint: {type: revolute, parent: ground, axis: [0, 0, 1]}
planar: true
outputs:
  a: {kind: joint_coordinate, body: cloud}
"""
    with pytest.raises(SceneError, match=r"bodies\[0\]\.frame: .*material point 'root'"):
        prepare(parse_scene(text))


@pytest.mark.slow   # about 18 s per frame: run in CI with the slow cases
@pytest.mark.parametrize("frame", ["centroidal", "buckens", "tisserand"])
def test_free_root_in_another_frame_carries_its_children_and_conserves(frame):
    """A free-floating flexible beam in the centroidal or Buckens frame with a rigid body on a material
    point: energy and angular momentum stay constant (tumbling in 3-D)."""
    from symflex.scene import parse_scene
    prep = prepare(parse_scene(FREE_CHAIN_FRAME.format(frame=frame)))
    assert prep.parts[0].spec.frame == frame
    res = simulate_scene(prep, build(prep))
    E = res.output("energy")
    H = np.stack([res.output("H_x"), res.output("H_z")], axis=1)
    assert np.abs(E - E[0]).max() < 1e-7 * abs(E[0])
    assert np.abs(H - H[0]).max() < 1e-7 * np.linalg.norm(H[0])
