"""Tests of symflex.bodies.beam against independent textbook references."""

import math

import numpy as np
import pytest

from symflex.bodies.base import ModalBody
from symflex.bodies.beam import beam_body, beam_roots, beam_shape

# Textbook beta_k L (e.g. Blevins, Formulas for Natural Frequency and Mode Shape)
TEXTBOOK = {
    "clamped-free": [1.875104, 4.694091, 7.854757],
    "free-free": [4.730041, 7.853205, 10.995608],
    "pinned-free": [3.926602, 7.068583, 10.210176],
}
ENDS = tuple(TEXTBOOK)
PAR = dict(length=2.5, E=7.0e10, rho=2700.0, A=4.0e-4, Iy=2.0e-8, Iz=5.0e-8)
MASS = PAR["rho"] * PAR["A"] * PAR["length"]


def modal_mass(body):
    w = np.diag(body.mass_form)
    return np.einsum("q,iqa,jqa->ij", w, body.modes, body.modes)


def momentum(body):
    """integral psi dm and integral x psi dm per mode, shape (n, 3)."""
    w = np.diag(body.mass_form)
    x = body.nodes[:, 0]
    return np.einsum("q,iqa->ia", w, body.modes), np.einsum("q,q,iqa->ia", w, x, body.modes)


def textbook_shape(ends, b, xi):
    """Classical (overflow-prone but fine for small b) shape, unnormalised."""
    s = b * xi
    if ends == "clamped-free":
        sig = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        return np.cosh(s) - np.cos(s) - sig * (np.sinh(s) - np.sin(s))
    if ends == "free-free":
        sig = (np.cosh(b) - np.cos(b)) / (np.sinh(b) - np.sin(b))
        return np.cosh(s) + np.cos(s) - sig * (np.sinh(s) + np.sin(s))
    return np.sin(s) + np.sin(b) / np.sinh(b) * np.sinh(s)


def analytic_omega(body, ends, planes, n_modes, axial_modes):
    L, E, rho, A = PAR["length"], PAR["E"], PAR["rho"], PAR["A"]
    EI = {"y": E * PAR["Iz"], "z": E * PAR["Iy"]}
    out = []
    for p in planes:
        for b in beam_roots(ends, n_modes):
            out.append(b**2 * math.sqrt(EI[p] / (rho * A * L**4)))
    for k in range(1, axial_modes + 1):
        lam = k * math.pi if ends == "free-free" else (2 * k - 1) * math.pi / 2
        out.append(lam / L * math.sqrt(E / rho))
    return np.sort(out)


@pytest.mark.parametrize("ends", ENDS)
def test_roots_textbook(ends):
    r = beam_roots(ends, 3)
    np.testing.assert_allclose(r, TEXTBOOK[ends], rtol=1e-6)


@pytest.mark.parametrize("ends", ENDS)
def test_roots_satisfy_characteristic_equation(ends):
    r = beam_roots(ends, 25)
    assert np.all(np.diff(r) > 2.8)
    if ends == "clamped-free":
        res = np.cos(r) + 1 / np.cosh(r)
    elif ends == "free-free":
        res = np.cos(r) - 1 / np.cosh(r)
    else:
        res = np.tan(r) - np.tanh(r)
    assert np.abs(res).max() < 1e-13
    # asymptotics: (2k-1)pi/2, (2k+1)pi/2, (4k+1)pi/4
    k = np.arange(1, 26)
    asym = {"clamped-free": (2 * k - 1) * np.pi / 2, "free-free": (2 * k + 1) * np.pi / 2,
            "pinned-free": (4 * k + 1) * np.pi / 4}[ends]
    assert abs(r[-1] - asym[-1]) < 1e-12


@pytest.mark.parametrize("ends", ENDS)
def test_shape_matches_textbook_formula(ends):
    xi = np.linspace(0, 1, 41)
    for k, b in enumerate(beam_roots(ends, 4), start=1):
        phi, dphi, ddphi = beam_shape(ends, k, xi)
        ref = textbook_shape(ends, b, xi)
        ref = ref * np.sign(ref[-1]) / np.sqrt(np.trapezoid(textbook_shape(ends, b, np.linspace(0, 1, 200001)) ** 2,
                                                            dx=1 / 200000))
        np.testing.assert_allclose(phi, ref, atol=1e-8)
        # derivatives by central differences
        h = 1e-5
        xin = np.linspace(0.1, 0.9, 9)
        fp, fm = beam_shape(ends, k, xin + h)[0], beam_shape(ends, k, xin - h)[0]
        f0, d0, dd0 = beam_shape(ends, k, xin)
        np.testing.assert_allclose(d0, (fp - fm) / (2 * h), atol=1e-7 * b**2)
        np.testing.assert_allclose(dd0, (fp - 2 * f0 + fm) / h**2, atol=1e-4 * b**2)


@pytest.mark.parametrize("ends", ENDS)
def test_boundary_conditions(ends):
    for k in (1, 2, 5, 12):
        b = beam_roots(ends, k)[-1]
        phi, dphi, ddphi = beam_shape(ends, k, np.array([0.0, 1.0]))
        assert phi[1] > 0
        assert abs(ddphi[1]) < 1e-11 * b**2  # free end: no moment
        if ends == "clamped-free":
            assert abs(phi[0]) < 1e-13 and abs(dphi[0]) < 1e-12 * b
        elif ends == "pinned-free":
            assert abs(phi[0]) < 1e-13 and abs(ddphi[0]) < 1e-11 * b**2
        else:
            assert abs(ddphi[0]) < 1e-11 * b**2


@pytest.mark.parametrize("ends", ENDS)
@pytest.mark.parametrize("n_quad", [None, 97])
def test_modal_mass_stiffness_frequencies(ends, n_quad):
    planes, nb, na = ("y", "z"), 5, 2
    body = beam_body("b", **PAR, ends=ends, planes=planes, n_modes=nb, axial_modes=na, n_quad=n_quad)
    assert isinstance(body, ModalBody)
    body.check()
    n = 2 * nb + na
    assert body.n_modes == n
    M = modal_mass(body)
    np.testing.assert_allclose(np.diag(M), MASS, rtol=1e-12)
    assert np.abs(M / MASS - np.diag(np.diag(M)) / MASS).max() < 1e-10
    K = body.stiffness
    np.testing.assert_array_equal(K, K.T)
    assert np.abs(K - np.diag(np.diag(K))).max() < 1e-10 * np.diag(K).max()
    omega_ref = analytic_omega(body, ends, planes, nb, na)
    np.testing.assert_allclose(np.sqrt(np.diag(K) / np.diag(M)), omega_ref, rtol=1e-8)
    np.testing.assert_allclose(2 * np.pi * body.frequencies_hz, omega_ref, rtol=1e-12)
    assert np.all(np.diff(body.frequencies_hz) >= 0)
    # tip displacement positive in every mode
    assert np.all(body.points["tip"].modes.sum(axis=1) > 0)
    assert np.all(np.count_nonzero(body.modes.reshape(n, -1, 3).any(axis=1), axis=1) == 1)


def test_free_free_orthogonal_to_rigid_motion():
    body = beam_body("ff", **PAR, ends="free-free", planes=("y", "z"), n_modes=6, axial_modes=3)
    p, px = momentum(body)
    L = PAR["length"]
    assert np.abs(p).max() < 1e-10 * MASS * L
    # rigid rotations about z (y-bending) and y (z-bending): integral x psi dm = 0
    assert np.abs(px[:, 1:]).max() < 1e-10 * MASS * L


def test_pinned_free_orthogonal_to_rotation_about_pin():
    body = beam_body("pf", **PAR, ends="pinned-free", n_modes=6)
    _, px = momentum(body)
    assert np.abs(px).max() < 1e-10 * MASS * PAR["length"]
    np.testing.assert_allclose(body.points["root"].modes, 0, atol=1e-13)


def test_clamped_free_root_and_tip_points():
    L = PAR["length"]
    body = beam_body("cf", **PAR, ends="clamped-free", planes=("y", "z"), n_modes=4, points={"q": 0.3 * L})
    assert set(body.points) == {"root", "mid", "tip", "q"}
    root = body.points["root"]
    np.testing.assert_allclose(root.modes, 0, atol=1e-13)
    np.testing.assert_allclose(root.rotations, 0, atol=1e-12)
    # Iz = 2.5 Iy: y-bending (E Iz) is sqrt(2.5) stiffer in frequency than z-bending (E Iy),
    # so with roots^2 ~ 3.5, 22.0, 61.7, 120.9 the sorted order alternates z, y
    order = [("z", 1), ("y", 1), ("z", 2), ("y", 2), ("z", 3), ("y", 3), ("z", 4), ("y", 4)]
    f = body.frequencies_hz
    assert np.all(np.diff(f) > 0)
    for name, xq in (("tip", L), ("mid", L / 2), ("q", 0.3 * L)):
        pt = body.points[name]
        np.testing.assert_allclose(pt.position, [xq, 0, 0])
        for i, (plane, k) in enumerate(order):
            phi, dphi, _ = beam_shape("clamped-free", k, np.array([xq / L]))
            if plane == "y":
                np.testing.assert_allclose(pt.modes[i], [0, phi[0], 0], atol=1e-12)
                np.testing.assert_allclose(pt.rotations[i], [0, 0, dphi[0] / L], atol=1e-12)
            else:
                np.testing.assert_allclose(pt.modes[i], [0, 0, phi[0]], atol=1e-12)
                np.testing.assert_allclose(pt.rotations[i], [0, -dphi[0] / L, 0], atol=1e-12)
    np.testing.assert_allclose(np.abs(body.points["tip"].modes).sum(axis=1), 2.0, rtol=1e-12)


def test_point_modes_consistent_with_nodes():
    """A point placed on a node reproduces that node's mode vectors."""
    body0 = beam_body("b", **PAR, ends="pinned-free", planes=("z",), n_modes=3, axial_modes=2)
    xq = body0.nodes[7, 0]
    body = beam_body("b", **PAR, ends="pinned-free", planes=("z",), n_modes=3, axial_modes=2, points={"n7": xq})
    np.testing.assert_allclose(body.points["n7"].modes, body.modes[:, 7, :], atol=1e-13)
    axial = np.abs(body.modes[:, :, 0]).max(axis=1) > 0
    assert axial.sum() == 2
    np.testing.assert_allclose(body.points["n7"].rotations[axial], 0)


def test_tie_order_and_central_inertia():
    par = dict(PAR, Iz=None)
    body = beam_body("b", **par, ends="free-free", planes=("z", "y"), n_modes=2)
    assert np.all(body.modes[0::2, :, 2] == 0) and np.all(body.modes[1::2, :, 1] == 0)  # y first
    np.testing.assert_array_equal(body.frequencies_hz[0::2], body.frequencies_hz[1::2])
    Iy = PAR["Iy"]
    np.testing.assert_allclose(body.central_inertia, PAR["rho"] * PAR["length"] * np.diag([2 * Iy, Iy, Iy]))
    body = beam_body("b", **PAR, n_modes=1)
    np.testing.assert_allclose(np.diag(body.central_inertia),
                               PAR["rho"] * PAR["length"] * np.array([7e-8, 2e-8, 5e-8]))
    assert body.source and np.isclose(np.diag(body.mass_form).sum(), MASS, rtol=1e-14)


@pytest.mark.parametrize("ends", ENDS)
def test_high_modes_no_overflow(ends):
    body = beam_body("b", **PAR, ends=ends, n_modes=10)
    assert beam_roots(ends, 10)[-1] > 29
    assert np.all(np.isfinite(body.modes)) and np.all(np.isfinite(body.stiffness))
    M = modal_mass(body)
    assert np.abs(M / MASS - np.eye(10)).max() < 1e-10
    K = body.stiffness
    assert np.abs(K - np.diag(np.diag(K))).max() < 1e-10 * np.diag(K).max()
    np.testing.assert_allclose(np.sqrt(np.diag(K) / np.diag(M)), 2 * np.pi * body.frequencies_hz, rtol=1e-8)
    if ends == "free-free":
        p, px = momentum(body)
        assert max(np.abs(p).max(), np.abs(px).max()) < 1e-10 * MASS * PAR["length"]
    phi = beam_shape(ends, 20, np.linspace(0, 1, 101))
    assert all(np.all(np.isfinite(f)) for f in phi) and np.abs(phi[0]).max() < 3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(length=-2), r"length: must be .*> 0, got -2"),
        (dict(E=0), r"E: must be"),
        (dict(rho=float("nan")), r"rho: must be"),
        (dict(A="x"), r"A: must be"),
        (dict(Iz=-1.0), r"Iz: must be"),
        (dict(ends="clamped-clamped"), r"ends: must be one of .*'clamped-clamped'"),
        (dict(planes=("y", "x")), r"planes: .*'x'"),
        (dict(planes=("y", "y")), r"planes: .*repeat"),
        (dict(n_modes=2.5), r"n_modes: must be an integer >= 0, got 2.5"),
        (dict(n_modes=-1), r"n_modes: must be an integer"),
        (dict(axial_modes=True), r"axial_modes: must be an integer"),
        (dict(n_modes=0), r"at least one mode"),
        (dict(planes=(), n_modes=3), r"at least one mode"),
        (dict(points={"p": 3.0}), r"points: 'p' must have x in \[0, 2.5\], got 3.0"),
        (dict(points={"tip": 1.0}), r"points: name 'tip' is reserved"),
        (dict(n_quad=1), r"n_quad: must be an integer >= 2"),
    ],
)
def test_validation(kwargs, match):
    args = dict(PAR, **{k: v for k, v in kwargs.items() if k in PAR})
    opts = {k: v for k, v in kwargs.items() if k not in PAR}
    with pytest.raises(ValueError, match=match):
        beam_body("b", **args, **opts)


def test_helper_validation():
    with pytest.raises(ValueError, match="ends"):
        beam_roots("free", 2)
    with pytest.raises(ValueError, match="k: must be an integer >= 1"):
        beam_shape("free-free", 0, 0.5)
    assert beam_roots("free-free", 0).shape == (0,)
    assert beam_body("ax", **PAR, planes=(), n_modes=0, axial_modes=2, ends="clamped-free").n_modes == 2


# -- rotary_inertia: the sections' rotary inertia rho I L in the rigid rotation, or none -----------------------


@pytest.mark.parametrize("rotary", [True, False])
def test_rotary_inertia_in_the_energy_of_a_rigid_rotation(rotary):
    """A beam turning rigidly about its end at omega: T = (m L^2/3 + rho L I) omega^2 / 2 about a bending
    axis and rho L (Iy + Iz) omega^2 / 2 about its own axis; with rotary_inertia off, m L^2/3 omega^2 / 2
    and nothing about the axis."""
    from symflex.invariants import compute_invariants
    body = beam_body("b", **PAR, ends="clamped-free", planes=("y", "z"), n_modes=2, rotary_inertia=rotary)
    J0 = compute_invariants(body).J0
    L, rho, Iy, Iz = PAR["length"], PAR["rho"], PAR["Iy"], PAR["Iz"]
    omega = 3.0
    for axis, arm, section in ((0, 0.0, Iy + Iz), (1, MASS * L**2 / 3, Iy), (2, MASS * L**2 / 3, Iz)):
        w = np.zeros(3)
        w[axis] = omega
        T = 0.5 * w @ J0 @ w
        assert T == pytest.approx(0.5 * (arm + (rho * L * section if rotary else 0.0)) * omega**2, rel=1e-13, abs=0.0)


HUB_BEAM = """
name: hub_beam_rotary
planar: true
bodies:
  - name: hub
    rigid: {{mass: 1.0, inertia: [0, 0, {Jh}]}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1]}}
  - name: beam
    beam: {{length: 1.0, E: 1.0e+7, rho: 1000, A: 0.01, I: 1.0e-4, ends: clamped-free, planes: [y], modes: 1{extra}}}
    joint: {{type: fixed, parent: hub, at: origin}}
outputs:
  w: {{kind: modal, body: beam, mode: 1}}
simulation: {{t_end: 0.1}}
"""


def test_rotary_inertia_shifts_the_free_hub_frequency():
    """A clamped beam (one mode) on a freely turning hub of inertia Jh: about rest, T = J th'^2/2 + S th' eta'
    + m eta'^2/2 and V = k eta^2/2, so omega^2 = k J / (J m - S^2), with J = Jh + m L^2/3 (+ rho L I with the
    section's rotary inertia), S = int rho A x phi dx, m = int rho A phi^2 dx, k = EI int phi''^2 dx from the
    textbook shape (here rho L I, 2.6 % of J, lowers the frequency by 6 %)."""
    from symflex.linearize import linear_modes
    from symflex.pipeline import build, prepare
    from symflex.scene import parse_scene
    L, E, rho, A, I, Jh = 1.0, 1.0e7, 1000.0, 0.01, 1.0e-4, 0.5
    from scipy.optimize import brentq
    b = brentq(lambda z: 1.0 + np.cos(z) * np.cosh(z), 1.5, 2.5, xtol=1e-15)   # cos b cosh b = -1
    x = np.linspace(0.0, L, 200001)
    s, sig = b * x / L, (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    phi = textbook_shape("clamped-free", b, x / L)
    d2 = (b / L)**2 * (np.cosh(s) + np.cos(s) - sig * (np.sinh(s) + np.sin(s)))
    m_eta, S = rho * A * np.trapezoid(phi**2, x), rho * A * np.trapezoid(x * phi, x)
    k = E * I * np.trapezoid(d2**2, x)
    got = {}
    for rotary in (True, False):
        extra = "" if rotary else ", rotary_inertia: false"
        prep = prepare(parse_scene(HUB_BEAM.format(Jh=Jh, extra=extra), "."))
        got[rotary] = linear_modes(prep, build(prep)).frequencies_hz[0]
        J = Jh + rho * A * L**3 / 3 + (rho * L * I if rotary else 0.0)
        ref = np.sqrt(k * J / (J * m_eta - S**2)) / (2 * np.pi)
        assert got[rotary] == pytest.approx(ref, rel=1e-8), (rotary, got[rotary], ref)
    assert got[False] / got[True] - 1 > 1e-3              # the shift is real, and upward: less inertia


def test_rotary_inertia_scene_key():
    from symflex.scene import parse_scene
    from symflex.validate import SceneError
    block = "length: 1, E: 1, rho: 1, A: 1, I: 1, ends: clamped-free"
    src = parse_scene(f"bodies:\n  - name: b\n    beam: {{{block}}}\n", ".").body.source
    assert "rotary_inertia" not in src                      # the default, as every scene before the key
    src = parse_scene(f"bodies:\n  - name: b\n    beam: {{{block}, rotary_inertia: false}}\n", ".").body.source
    assert src["rotary_inertia"] is False
    with pytest.raises(SceneError, match=r"bodies\[0\]\.beam\.rotary_inertia: must be true or false, got 'no'"):
        parse_scene(f"bodies:\n  - name: b\n    beam: {{{block}, rotary_inertia: 'no'}}\n", ".")
    with pytest.raises(ValueError, match="rotary_inertia: must be True or False, got 1"):
        beam_body("b", **PAR, rotary_inertia=1)
