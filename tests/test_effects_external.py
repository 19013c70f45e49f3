"""Each effect of docs/effects.md against a closed form that is not symflex's own full model.

Where each effect is checked (kept: its terms reproduce the closed form; dropped: the closed form of
the model without them):

| effect | closed form | test |
|---|---|---|
| coriolis_coupling, centrifugal_softening, inertia_variation, damping | a mass on an isotropic spring in a turning frame: roots of s^2 + (alpha + 2 i Om) s + omega_0^2 - Om^2 = 0 | this file |
| gyroscopic | torque-free axisymmetric body: Euler's precession at (I - J)/I omega_x | this file |
| geometric_stiffening | Southwell's coefficient (clamped-free, pinned-free), published Campbell values | tests/test_modes_cli.py |
| gravity, rigid_coupling, out_of_plane, axial_modes | uniform-load deflections q L^4 / 8EI (y and z), rho a L^2 / 2E | tests/test_point_loads.py |
"""

import numpy as np
import pytest

from symflex.effects import EFFECTS
from symflex.linearize import linear_modes
from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene

M_C, K_S, ALPHA = 1.0, 100.0, 0.4          # kg, N/m, 1/s (Rayleigh C = alpha Me)
OMEGA0 = np.sqrt(K_S / M_C)

# Mass c at the origin of a frame turning at Om about z, held by two springs along x and y from clamped
# nodes: an isotropic spring k in the plane, no centrifugal load at rest.
ISO = f"""
name: iso_{{tag}}
parameters: {{{{Om: 3.0}}}}
bodies:
  - name: cross
    lumped:
      masses: [1.0, 1.0, {M_C}]
      positions: [[-1, 0], [0, -1], [0, 0]]
      names: [a, b, c]
      springs: [[a, c, {K_S}], [b, c, {K_S}]]
      clamps: {{{{a: xy, b: xy}}}}
    frame: attached
    rayleigh: [{ALPHA}, 0]
planar: true
motion: {{{{type: prescribed, angle: "Om*t"}}}}
outputs:
  cx: {{{{kind: deflection, point: c, component: x}}}}
simulation: {{{{t_end: 1.0}}}}
{{effects}}
"""


def iso_closed_form(Om, coriolis=True, softening=True, damping=True):
    """With z = x + i y (body frame) Newton's law of c in the turning frame is
    m (z'' + 2 i Om z' - Om^2 z) + alpha m z' + k z = 0: the Coriolis term 2 i Om z', the centrifugal
    -Om^2 z (softening), the damping alpha z'. The real system's eigenvalues are the two roots of
    s^2 + (alpha + 2 i Om) s + omega_0^2 - Om^2 and their conjugates; reported as |s| and -Re s / |s| of
    the ones in the upper half plane, ascending."""
    a = ALPHA if damping else 0.0
    c = 2j * Om if coriolis else 0.0
    s = np.roots([1.0, a + c, OMEGA0 ** 2 - (Om ** 2 if softening else 0.0)])
    s = np.where(s.imag > 0, s, np.conj(s))
    s = s[np.argsort(np.abs(s))]
    return np.abs(s), -s.real / np.abs(s)


def iso_modes(dropped=None, Om=3.0):
    tag = dropped or "all"
    eff = f"effects: [{', '.join(e for e in EFFECTS if e != dropped)}]" if dropped else ""
    prep = prepare(parse_scene(ISO.format(tag=tag, effects=eff), "."))
    return linear_modes(prep, build(prep), parameters={"Om": Om})


def test_the_closed_form_in_limits():
    # at rest: omega_0 twice with zeta = alpha / (2 omega_0); undamped in a turning frame: omega_0 +- Om
    w, z = iso_closed_form(0.0)
    np.testing.assert_allclose(w, OMEGA0, rtol=1e-12)
    np.testing.assert_allclose(z, ALPHA / (2 * OMEGA0), rtol=1e-12)
    w, z = iso_closed_form(3.0, damping=False)
    np.testing.assert_allclose(w, [OMEGA0 - 3.0, OMEGA0 + 3.0], rtol=1e-12)


def test_a_mass_on_an_isotropic_spring_in_a_turning_frame():
    """Every effect kept: the frequencies and damping ratios of the roots of the closed form (the
    Coriolis coupling splits omega_0 = 10 into about 7 and 13 rad/s at Om = 3)."""
    for Om in (0.0, 3.0, 6.0):
        m = iso_modes(Om=Om)
        w, z = iso_closed_form(Om)
        np.testing.assert_allclose(2 * np.pi * m.frequencies_hz[:2], w, rtol=1e-9, err_msg=f"Om = {Om}")
        np.testing.assert_allclose(m.damping_ratios[:2], z, rtol=1e-7, err_msg=f"Om = {Om}")


# effect switched off -> the closed form without its term
WITHOUT = {
    "coriolis_coupling": dict(coriolis=False),      # G = 0: two equal frequencies sqrt(omega_0^2 - Om^2)
    "centrifugal_softening": dict(softening=False),  # no -Om^2: sqrt(omega_0^2 + Om^2) +- Om
    "inertia_variation": dict(softening=False),      # J2 = 0 takes the softening with it (J1 = 0 here)
    "damping": dict(damping=False),                  # omega_0 +- Om, zeta = 0
}


@pytest.mark.slow         # one build per effect
@pytest.mark.parametrize("effect", list(WITHOUT))
def test_switching_an_effect_off_gives_the_closed_form_without_its_term(effect):
    m = iso_modes(effect, Om=3.0)
    w, z = iso_closed_form(3.0, **WITHOUT[effect])
    np.testing.assert_allclose(2 * np.pi * m.frequencies_hz[:2], w, rtol=1e-9)
    np.testing.assert_allclose(m.damping_ratios[:2], z, rtol=1e-7, atol=1e-12)


# A free-free beam (Iy = Iz) tumbling without load, at rest elastically: the centrifugal and Euler loads
# on its axis are linear in x, i.e. rigid rotation fields, to which the mean-axes (Buckens) modes are
# orthogonal, so it stays undeformed and turns as a rigid axisymmetric body.
TUMBLE = """
name: precession_{tag}
bodies:
  - name: beam
    beam: {{length: 2.0, E: 7.0e10, rho: 2700.0, A: 1.0e-4, I: 8.0e-10, ends: free-free, planes: [y, z], modes: 1}}
    frame: buckens
initial: {{angular_velocity: [3.0, 2.0, 0.0]}}
outputs:
  wx: {{kind: angular_velocity, component: x}}
  wy: {{kind: angular_velocity, component: y}}
  wz: {{kind: angular_velocity, component: z}}
  tip_y: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 2.0, n_output: 101, integrator: adams, rtol: 1.0e-11, atol: 1.0e-13}}
{effects}
"""


def tumble(dropped=None):
    eff = f"effects: [{', '.join(e for e in EFFECTS if e != dropped)}]" if dropped else ""
    prep = prepare(parse_scene(TUMBLE.format(tag=dropped or "all", effects=eff), "."))
    return simulate_scene(prep, build(prep))


def euler_precession(t, wx=3.0, wy=2.0):
    """Euler's equations of an axisymmetric body (I_y = I_z = I about the centre, J about the axis x):
    omega_x constant, omega_y + i omega_z = wy exp(-i p t), p = (I - J) / I omega_x. For the beam
    I = rho A L^3 / 12 + rho I_sec L, J = 2 rho I_sec L (the cross-section's polar inertia)."""
    rho, A, Isec, L = 2700.0, 1.0e-4, 8.0e-10, 2.0
    Ib, J = rho * A * L ** 3 / 12 + rho * Isec * L, 2 * rho * Isec * L
    p = (Ib - J) / Ib * wx
    return np.full_like(t, wx), wy * np.cos(p * t), -wy * np.sin(p * t)


@pytest.mark.slow   # a build of its own (8 s)
def test_a_torque_free_tumbling_beam_precesses_as_eulers_equations_say():
    r = tumble()
    for nm, ref in zip(("wx", "wy", "wz"), euler_precession(r.t)):
        np.testing.assert_allclose(r.output(nm), ref, rtol=0, atol=1e-8)
    assert np.abs(r.output("tip_y")).max() < 1e-12           # it stays undeformed


@pytest.mark.slow
def test_without_the_gyroscopic_terms_the_angular_velocity_stays_constant():
    """Without the transport terms -omega x H the rotation row is J omega' = 0: omega keeps its value,
    which the rigid body does not (it precesses by 6 rad in 2 s)."""
    r = tumble("gyroscopic")
    for nm, w0 in (("wx", 3.0), ("wy", 2.0), ("wz", 0.0)):
        np.testing.assert_allclose(r.output(nm), w0, rtol=0, atol=1e-10)
