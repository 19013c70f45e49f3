"""Loads on flexible bodies against closed forms of the Euler-Bernoulli cantilever.

Every reference is computed here from the beam's characteristic equations, not from symflex's modes:

* clamped-free bending, 1 + cos(b) cosh(b) = 0 (b = beta_k L); the mode scaled to modal mass
  m = rho A L has |phi_k(L)| = 2, frequency omega_k = b_k^2 sqrt(EI / (m L^3));
* clamped-free axial modes phi_k = sqrt(2) sin((2k - 1) pi x / 2L), omega_k = (2k - 1) pi c / 2L,
  c = sqrt(E / rho).

A static load is carried by each mode as eta_k = Q_k / (m omega_k^2) (Q_k the modal force), so the
n-mode model's static deflection is a closed-form sum, which tends to the beam's PL^3/3EI, qL^4/8EI,
rho a L^2 / 2E as n grows. The scenes are critically damped (damping_ratio 1) so that the response
settles on the static one within the run.
"""

import numpy as np
import pytest
from scipy.optimize import brentq

from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene

L, E, RHO, A, I = 1.0, 7.0e10, 2700.0, 1.0e-4, 8.0e-10
MASS, EI = RHO * A * L, E * I
N_MODES = 4


def clamped_free_roots(n):
    """The first n roots of 1 + cos b cosh b = 0, written as cos b + 1/cosh b = 0 (no overflow)."""
    g = lambda b: np.cos(b) + 1.0 / np.cosh(b)                # noqa: E731
    return np.array([brentq(g, (k + 0.3) * np.pi, (k + 0.8) * np.pi) for k in range(n)])


def clamped_free_mode(b, x):
    """Mode with root b at x (L = 1 units), normalized to int_0^1 phi^2 = 1, sign phi(1) > 0."""
    s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    phi = lambda y: np.cosh(b * y) - np.cos(b * y) - s * (np.sinh(b * y) - np.sin(b * y))   # noqa: E731
    g, w = np.polynomial.legendre.leggauss(80)
    y = 0.5 * (g + 1)
    norm = np.sqrt(0.5 * w @ phi(y) ** 2)
    return phi(x) / norm * np.sign(phi(1.0))


def tip_load_deflection(P, EI_, n):
    """Tip deflection of the n-mode cantilever under a tip force P: sum_k phi_k(L)^2 P / (m omega_k^2)
    = 4 P L^3 / EI sum_k 1 / b_k^4 (the full sum is 1/12: PL^3 / 3EI)."""
    return 4.0 * P * L ** 3 / EI_ * np.sum(1.0 / clamped_free_roots(n) ** 4)


def uniform_load_deflection(q, EI_, n):
    """Tip deflection under a uniform load q (N/m): sum_k phi_k(L) q int phi_k / (m omega_k^2)
    (the full sum is q L^4 / 8 EI)."""
    g, w = np.polynomial.legendre.leggauss(80)
    y = 0.5 * (g + 1)
    out = 0.0
    for b in clamped_free_roots(n):
        phi_int = 0.5 * w @ clamped_free_mode(b, y)            # int_0^1 phi dx / L
        out += clamped_free_mode(b, 1.0) * q * L * phi_int / (MASS * b ** 4 * EI_ / (MASS * L ** 3))
    return out


def axial_uniform_load_deflection(a, n):
    """Tip stretch of the n-axial-mode rod under the inertial load of a base acceleration a along its
    axis (-rho A a per length): sum_k (-1)^(k+1) 16 (-a) L^2 / (c^2 (2k-1)^3 pi^3) -> -rho a L^2 / 2E."""
    k = np.arange(1, n + 1)
    return np.sum((-1.0) ** (k + 1) * 16.0 * (-a) * L ** 2 * RHO / (E * (2 * k - 1) ** 3 * np.pi ** 3))


def test_the_closed_forms_tend_to_the_beam_formulas():
    """The references themselves: many modes give the textbook static deflections."""
    assert tip_load_deflection(1.0, EI, 40) == pytest.approx(L ** 3 / (3 * EI), rel=1e-6)
    assert uniform_load_deflection(1.0, EI, 12) == pytest.approx(L ** 4 / (8 * EI), rel=1e-6)
    assert axial_uniform_load_deflection(1.0, 200) == pytest.approx(-RHO * L ** 2 / (2 * E), rel=1e-6)
    assert clamped_free_roots(3) == pytest.approx([1.8751040687, 4.6940911330, 7.8547574382], rel=1e-9)


# A clamped beam on a hub turning at Om (a parameter) about z, a tip force of body components
# (follower, Pb) and one of inertial components (Pi), both along y.
TIP = f"""
name: tip_loads
parameters: {{Om: 0.0, Pb: 0.0, Pi: 0.0}}
bodies:
  - name: beam
    beam: {{length: {L}, E: {E}, rho: {RHO}, A: {A}, I: {I}, ends: clamped-free, modes: {N_MODES}}}
    frame: attached
    damping_ratio: 1.0
planar: true
motion: {{type: prescribed, angle: "Om*t"}}
loads:
  - {{type: force, point: tip, frame: body, value: [0, "Pb", 0]}}
  - {{type: force, point: tip, frame: inertial, value: [0, "Pi", 0]}}
outputs:
  tip_y: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 3.0, n_output: 301, rtol: 1.0e-10, atol: 1.0e-14}}
"""


@pytest.fixture(scope="module")
def tip_model():
    prep = prepare(parse_scene(TIP, "."))
    return prep, build(prep)


def _run(prep_b, **params):
    from dataclasses import replace
    prep, b = prep_b
    sc = replace(prep.scene, parameters={**prep.scene.parameters, **params})
    return simulate_scene(replace(prep, scene=sc), b)


def test_static_tip_load_is_the_cantilevers_deflection(tip_model):
    """At rest, a tip force P settles on the 4-mode static deflection, 4.4e-4 below PL^3/3EI."""
    P = 2.0
    y = _run(tip_model, Pb=P).output("tip_y")
    assert y[-1] == pytest.approx(tip_load_deflection(P, EI, N_MODES), rel=1e-8)
    assert y[-1] == pytest.approx(P * L ** 3 / (3 * EI), rel=1e-3)


def test_follower_and_inertial_tip_loads_on_a_turning_hub(tip_model):
    """On a hub turning at Om (no axial modes: the modal equations decouple and are linear),
    eta_k'' + 2 omega_k eta_k' + (omega_k^2 - Om^2) eta_k = phi_k(L) F_y(t) / m, with the in-plane
    centrifugal softening -Om^2. A follower force keeps its body components: the deflection settles on
    sum phi_k(L)^2 P / (m (omega_k^2 - Om^2)). An inertial force along y has the body component
    P cos(Om t): the steady response is Re[P e^(i Om t) sum phi_k(L)^2 / (m (omega_k^2 - 2 Om^2 +
    2 i omega_k Om))]."""
    Om, P = 8.0, 2.0                                  # 0.16 of the first bending frequency
    w = clamped_free_roots(N_MODES) ** 2 * np.sqrt(EI / (MASS * L ** 3))
    follower = _run(tip_model, Om=Om, Pb=P)
    static = np.sum(4.0 * P / (MASS * (w ** 2 - Om ** 2)))
    assert follower.output("tip_y")[-1] == pytest.approx(static, rel=1e-7)
    assert static > 1.02 * tip_load_deflection(P, EI, N_MODES)   # softening visible (2.6 %)
    inertial = _run(tip_model, Om=Om, Pi=P)
    t = inertial.t
    H = np.sum(4.0 / (MASS * (w ** 2 - 2 * Om ** 2 + 2j * w * Om)))
    steady = np.real(P * np.exp(1j * Om * t) * H)
    late = t > 1.5                                    # transients decay like exp(-omega_1 t), omega_1 = 51/s
    np.testing.assert_allclose(inertial.output("tip_y")[late], steady[late], rtol=0, atol=1e-7 * abs(static))


# A clamped beam bending in y and z (Iz != Iy) with axial modes, on a base translating with constant
# acceleration (ax, 0, az) under gravity along -y: three static loads of uniform distribution.
SAG = f"""
name: sag_{{tag}}
parameters: {{{{ax: 0.0, az: 0.0}}}}
bodies:
  - name: beam
    beam: {{{{length: {L}, E: {E}, rho: {RHO}, A: {A}, Iy: {I}, Iz: {2 * I}, ends: clamped-free,
           planes: [y, z], modes: {N_MODES}, axial_modes: 2}}}}
    frame: attached
    damping_ratio: 1.0
gravity: [0, -9.81, 0]
motion: {{{{type: prescribed, position: ["ax*t^2/2", 0, "az*t^2/2"]}}}}
outputs:
  tip_x: {{{{kind: deflection, point: tip, component: x}}}}
  tip_y: {{{{kind: deflection, point: tip, component: y}}}}
  tip_z: {{{{kind: deflection, point: tip, component: z}}}}
simulation: {{{{t_end: 2.0, n_output: 21, rtol: 1.0e-10, atol: 1.0e-14}}}}
{{effects}}
"""


def sag_run(tag="all", effects="", **params):
    from dataclasses import replace
    prep = prepare(parse_scene(SAG.format(tag=tag, effects=effects), "."))
    sc = replace(prep.scene, parameters={**prep.scene.parameters, **params})
    return simulate_scene(replace(prep, scene=sc), build(prep))


@pytest.mark.slow   # a build of its own (4 to 13 s)
def test_gravity_sag_and_base_acceleration_are_the_uniform_load_deflections():
    """Gravity g along -y is the uniform load q = -m g / L: tip y = -(g m/L) L^4 / 8 E Iz (4 modes).
    A base acceleration az along z loads the beam with -m az / L (d'Alembert): tip z with E Iy; one
    along x stretches the rod by -rho ax L^2 / 2E (2 axial modes: 0.6 % below it)."""
    g, az, ax = 9.81, 4.0, 3.0e4
    r = sag_run(ax=ax, az=az)
    q = MASS / L
    assert r.output("tip_y")[-1] == pytest.approx(uniform_load_deflection(-q * g, 2 * EI, N_MODES), rel=1e-7)
    assert r.output("tip_y")[-1] == pytest.approx(-q * g * L ** 4 / (8 * 2 * EI), rel=1e-3)
    assert r.output("tip_z")[-1] == pytest.approx(uniform_load_deflection(-q * az, EI, N_MODES), rel=1e-7)
    assert r.output("tip_x")[-1] == pytest.approx(axial_uniform_load_deflection(ax, 2), rel=1e-7)
    assert r.output("tip_x")[-1] == pytest.approx(-RHO * ax * L ** 2 / (2 * E), rel=1e-2)


# effect switched off -> (output that must vanish, outputs that must stay as with every effect)
DROPPED = {
    "gravity": (("tip_y",), ("tip_z", "tip_x")),
    "out_of_plane": (("tip_z",), ("tip_y", "tip_x")),
    "axial_modes": (("tip_x",), ("tip_y", "tip_z")),
    # the base acceleration reaches the modes only through S (S^T v'), and so does gravity (S_eff^T A^T g)
    "rigid_coupling": (("tip_x", "tip_y", "tip_z"), ()),
}


@pytest.mark.slow        # one build per effect
@pytest.mark.parametrize("effect", list(DROPPED))
def test_switching_an_effect_off_removes_exactly_its_load_path(effect):
    """gravity off: no sag; out_of_plane off: no z bending; axial_modes off: no stretch; rigid_coupling
    off: no load reaches the modes; the other load paths keep their closed-form deflections (as with
    every effect, checked above)."""
    from symflex.effects import EFFECTS
    keep = [e for e in EFFECTS if e != effect]
    full = sag_run(ax=3.0e4, az=4.0)
    r = sag_run(tag=effect, effects=f"effects: [{', '.join(keep)}]", ax=3.0e4, az=4.0)
    gone, kept = DROPPED[effect]
    # nothing loads that path any more: what is left is the integrator's noise
    for nm in gone:
        assert np.abs(r.output(nm)).max() < 1e-12 * abs(full.output(nm)[-1]), nm
    for nm in kept:
        assert r.output(nm)[-1] == pytest.approx(full.output(nm)[-1], rel=1e-7)


@pytest.mark.slow   # a build of its own (4 to 13 s)
def test_a_torque_on_a_free_flexible_body_changes_its_angular_momentum_at_that_rate():
    """A torque acts on the frame; with no other load dH/dt = tau (inertial components): H_z = tau t from
    rest, whatever the beam's vibration."""
    text = f"""
name: torqued_beam
bodies:
  - name: beam
    beam: {{length: 2.0, E: {E}, rho: {RHO}, A: {A}, I: {I}, ends: free-free, modes: 2}}
    frame: buckens
planar: true
initial: {{modes: [0.01]}}
loads:
  - {{type: torque, value: [0, 0, "0.05"]}}
outputs:
  H_z: {{kind: angular_momentum, component: z}}
  defl: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 2.0, n_output: 41, integrator: adams, rtol: 1.0e-11, atol: 1.0e-13}}
"""
    prep = prepare(parse_scene(text, "."))
    r = simulate_scene(prep, build(prep))
    np.testing.assert_allclose(r.output("H_z"), 0.05 * r.t, rtol=0, atol=1e-9 * 0.05 * r.t[-1])
    assert np.ptp(r.output("defl")) > 1e-3


def hermite_cantilever(n_el, path):
    """Finite elements written here: n_el cubic (Hermite) beam elements, DOFs y, rz per node, lumped
    masses; Hermite elements give the exact tip deflection under a tip load."""
    le = L / n_el
    k = EI / le ** 3 * np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le ** 2, -6 * le, 2 * le ** 2],
                                 [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le ** 2, -6 * le, 4 * le ** 2]])
    nd = 2 * (n_el + 1)
    K = np.zeros((nd, nd))
    for e in range(n_el):
        K[2 * e:2 * e + 4, 2 * e:2 * e + 4] += k
    m = np.full(n_el + 1, MASS / n_el)
    m[[0, -1]] /= 2
    M = np.diag(np.repeat(m, 2) * np.tile([1.0, 1e-3 * le ** 2], n_el + 1))   # small rotary inertia
    nodes = np.c_[np.linspace(0, L, n_el + 1), np.zeros(n_el + 1)]
    np.savez(path, M=M, K=K, nodes=nodes, dofs="yrz")
    return M, K


@pytest.mark.slow   # a build of its own (4 to 13 s)
def test_a_simulated_finite_element_cantilever_settles_on_PL3_over_3EI(tmp_path):
    """A simulated FE body (matrices written here, all 8 modes of 4 Hermite elements kept, critically
    damped) under a tip force settles on the exact static deflection PL^3/3EI: cubic elements
    reproduce the cubic deflection line of a tip load exactly, so only the integration error is left."""
    n_el, P = 4, 2.0
    hermite_cantilever(n_el, tmp_path / "cant.npz")
    text = f"""
name: fe_cantilever
bodies:
  - name: cant
    fe: {{file: cant.npz, modes: {2 * n_el}, clamped_nodes: [0], points: {{tip: {n_el}}}}}
    frame: attached
    damping_ratio: 1.0
planar: true
motion: {{type: prescribed}}
loads:
  - {{type: force, point: tip, value: [0, {P}, 0]}}
outputs:
  tip_y: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 2.0, n_output: 21, rtol: 1.0e-10, atol: 1.0e-14}}
"""
    prep = prepare(parse_scene(text, tmp_path))
    r = simulate_scene(prep, build(prep))
    assert r.output("tip_y")[-1] == pytest.approx(P * L ** 3 / (3 * EI), rel=1e-7)
