"""Beam modes under tip loads are the exact eigenfunctions of the beam carrying a rigid tip body.

The reference is the Euler-Bernoulli beam w(x) e^{i omega t}, EI w'''' = rho A omega^2 w, held at
x = 0 and carrying at x = L a rigid body of mass M and rotary inertia J (centre of mass at the tip).
Hamilton's principle leaves the boundary terms [EI w'' dw' - EI w''' dw] at x = L against the
tip body's -M w_tt dw - J w_xtt dw', so the tip conditions are

    EI w''(L) = J omega^2 w'(L),        EI w'''(L) = -M omega^2 w(L),

and at the root w = w' = 0 (clamped) or w = w'' = 0 (pinned). With
w = C1 cosh(beta x) + C2 sinh(beta x) + C3 cos(beta x) + C4 sin(beta x) and
omega^2 = EI beta^4 / (rho A) the four conditions are a 4x4 linear system; its determinant's roots
(scanned, then brentq) are the frequencies, solved here without the code under test.

The links are those of examples/two_link_arm.yaml (L 0.5 m, EI 1 N m^2, rho A 0.2 kg/m): link 1
carries M = 1.2 kg, J = 0.133833 kg m^2, link 2 M = 0.1 kg, J = 5e-4 kg m^2. A system of one link,
fixed to the ground at its root, with a rigid body on a fixed joint at its tip, has with two modes
the two lowest frequencies of that problem: the bound is the issue's, 1e-4 relative. The link's
frame does not move, so the section's own rotary inertia (rho I L = 1e-6 kg m^2, in the rigid
rotation only) does not enter; the pinned link turns on its joint, so there it is switched off
(``rotary_inertia: false``) to match the reference, which has none.
"""

import numpy as np
import pytest
from scipy.optimize import brentq

from symflex.bodies.beam import beam_body
from symflex.linearize import linear_modes
from symflex.pipeline import build, prepare
from symflex.scene import parse_scene

L, EI, RHO_A = 0.5, 1.0, 0.2                    # the arm's links: E 1e9, I 1e-9, rho 2000, A 1e-4
LINKS = {"link1": (1.2, 0.133833), "link2": (0.1, 5.0e-4)}
BEAM = "length: 0.5, E: 1.0e+9, rho: 2000, A: 1.0e-4, I: 1.0e-9, planes: [y]"


def exact_frequencies_hz(M, J, n, root="clamped"):
    """The first n frequencies of the held beam with a tip body, from the 4x4 determinant of its boundary conditions."""
    def det(beta):                       # beta: scalar or array
        beta = np.asarray(beta, dtype=float)
        w2 = EI * beta**4 / RHO_A
        x = beta * L
        ch, sh, c, s = np.cosh(x), np.sinh(x), np.cos(x), np.sin(x)
        one, zero = np.ones_like(x), np.zeros_like(x)
        if root == "clamped":            # w(0) = 0, w'(0) = 0 (divided by beta)
            rows = [[one, zero, one, zero], [zero, one, zero, one]]
        else:                            # w(0) = 0, w''(0) = 0 (divided by beta^2)
            rows = [[one, zero, one, zero], [one, zero, -one, zero]]
        moment = (EI * beta**2 * np.array([ch, sh, -c, -s])           # EI w''(L) - J omega^2 w'(L)
                  - J * w2 * beta * np.array([sh, ch, -s, c]))
        shear = (EI * beta**3 * np.array([sh, ch, s, -c])             # EI w'''(L) + M omega^2 w(L)
                 + M * w2 * np.array([ch, sh, c, s]))
        m = np.array(rows + [moment / np.abs(moment).max(axis=0), shear / np.abs(shear).max(axis=0)])
        return np.linalg.det(np.moveaxis(m, (0, 1), (-2, -1)))
    betas = np.linspace(0.02, 24.0, 12000) / L           # beta L to 24: past the sixth root, steps of 0.002
    v = det(betas)
    roots = [brentq(det, betas[i], betas[i + 1], xtol=1e-15, rtol=1e-14)
             for i in range(betas.size - 1) if v[i] * v[i + 1] < 0][:n]
    assert len(roots) == n
    return np.array(roots)**2 * np.sqrt(EI / RHO_A) / (2 * np.pi)


SCENE = """
name: link_under_tip_body_{root}
planar: true
bodies:
  - name: link
    beam: {{{beam}, ends: {ends}, modes: 2, tip_mass: {M}, tip_inertia: {J}{extra}}}
    joint: {{type: {joint}, parent: ground, axis: [0, 0, 1]}}
  - name: tip_body
    rigid: {{mass: {M}, inertia: [0, 0, {J}]}}
    joint: {{type: fixed, parent: link, at: tip}}
outputs:
  w1: {{kind: modal, body: link, mode: 1}}
simulation: {{t_end: 0.1}}
"""


def system_frequencies(M, J, root="clamped", extra=""):
    ends, joint = ("clamped-free", "fixed") if root == "clamped" else ("pinned-free", "revolute")
    text = SCENE.format(root=root, beam=BEAM, ends=ends, M=M, J=J, extra=extra, joint=joint)
    prep = prepare(parse_scene(text, "."))
    return linear_modes(prep, build(prep)).frequencies_hz, prep.parts[0].body


@pytest.mark.parametrize("link", sorted(LINKS))
def test_clamped_link_with_its_tip_body_has_the_exact_frequencies(link):
    M, J = LINKS[link]
    ref = exact_frequencies_hz(M, J, 2)
    got, body = system_frequencies(M, J)
    rel = np.abs(got[:2] / ref - 1)
    print(f"{link}: exact {ref} Hz, system {got[:2]} Hz, relative error {rel}")
    assert got.size == 2 and np.all(rel < 1e-4), (got, ref)
    assert np.all(np.abs(body.frequencies_hz / ref - 1) < 1e-4), body.frequencies_hz
    # the section's rotary inertia moves nothing while the link's frame stands still
    off, _ = system_frequencies(M, J, extra=", rotary_inertia: false")
    assert np.allclose(off, got, rtol=1e-12, atol=0.0), (off, got)


def test_pinned_link_on_a_free_joint_with_its_tip_body_has_the_exact_frequencies():
    """A pinned link turning freely on its joint: the rigid rotation is the joint's, the two elastic
    modes those of the pinned beam with the tip body (rotary_inertia off: the reference has none)."""
    M, J = LINKS["link1"]
    ref = exact_frequencies_hz(M, J, 2, root="pinned")
    got, _ = system_frequencies(M, J, root="pinned", extra=", rotary_inertia: false")
    rel = np.abs(got[:2] / ref - 1)
    print(f"pinned link1: exact {ref} Hz, system {got[:2]} Hz, relative error {rel}")
    assert np.all(rel < 1e-4), (got, ref)


@pytest.mark.parametrize("ends", ["clamped-free", "pinned-free"])
@pytest.mark.parametrize("M, J", [LINKS["link1"], LINKS["link2"], (0.0, 0.02), (0.3, 0.0)])
def test_beam_modes_under_tip_loads_are_the_eigenfunctions(ends, M, J):
    """The beam's own frequencies_hz (six modes) are the determinant's roots, and its modes are orthogonal
    in the mass form with the tip body and in the stiffness, with Rayleigh quotients omega^2."""
    body = beam_body("link", length=L, E=1.0e9, rho=2000.0, A=1.0e-4, Iy=1.0e-9, ends=ends, planes=["y"],
                     n_modes=6, tip_mass=M, tip_inertia=J)
    ref = exact_frequencies_hz(M, J, 6, root=ends.split("-")[0])
    assert np.all(np.abs(body.frequencies_hz / ref - 1) < 1e-9), (body.frequencies_hz, ref)
    tip = body.points["tip"]
    mass = (np.einsum("pq,ipa,jqa->ij", body.mass_form, body.modes, body.modes)
            + M * tip.modes @ tip.modes.T + J * tip.rotations @ tip.rotations.T)
    d = np.sqrt(np.diag(mass))
    assert np.abs(mass / np.outer(d, d) - np.eye(6)).max() < 1e-9
    k = np.diag(body.stiffness)
    assert np.abs(body.stiffness / np.sqrt(np.outer(k, k)) - np.eye(6)).max() < 1e-9
    assert np.allclose(k / np.diag(mass), (2 * np.pi * ref)**2, rtol=1e-9, atol=0.0)


def test_spin_modes_with_tip_loads_start_from_the_loaded_modes():
    """At a negligible spin rate the Ritz modes (spin shares ``ritz``) are the loaded beam's: its basis
    now holds the exact eigenfunctions (the clamped-free basis was 4 % off in the second mode)."""
    M, J = LINKS["link1"]
    body = beam_body("link", length=L, E=1.0e9, rho=2000.0, A=1.0e-4, Iy=1.0e-9, ends="clamped-free",
                     planes=["y"], n_modes=2, tip_mass=M, tip_inertia=J, spin=(0.0, 0.0, 1e-6))
    ref = exact_frequencies_hz(M, J, 2)
    assert np.all(np.abs(body.frequencies_hz / ref - 1) < 1e-9), (body.frequencies_hz, ref)


@pytest.mark.parametrize("block, match", [
    ("ends: free-free, modes: 2, tip_mass: 1.0", r"bodies\[0\]\.beam\.tip_mass: modes under tip loads need a held root"),
    ("ends: clamped-free, modes: 2, tip_inertia: 1.0, axial_modes: 1",
     r"bodies\[0\]\.beam\.tip_inertia: not available together with axial_modes"),
])
def test_tip_loads_that_are_refused(block, match):
    from symflex.validate import SceneError
    text = f"bodies:\n  - name: b\n    beam: {{{BEAM}, {block}}}\n"
    with pytest.raises(SceneError, match=match):
        parse_scene(text, ".")
    with pytest.raises(ValueError, match="tip_mass, tip_inertia"):
        beam_body("b", length=L, E=1.0, rho=1.0, A=1.0, Iy=1.0, ends="free-free", tip_mass=1.0)
