"""Frames differ in cost, not physics.

One lumped body, one initial motion, simulated in every frame choice with
the complete mode basis (all elastic modes kept). The linear floating-frame
model is exact to first order in the deformation; its strain energy is not
invariant under finite rotations of the deformation field, so genuinely
different frames (a frame clamped to two particles, the exact Tisserand
frame, the mean axes) agree up to terms of second order in the deformation.
The tests check exactly that: the same motion for frames related by a
change of elastic coordinates, and differences that shrink like the square
of the deformation amplitude for the others, bounded by that second-order
term. With truncated modes the frames are different models: each misses the
motion of its dropped modes, and the error is bounded by that motion.
"""

import numpy as np
import pytest

from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene

# a planar body of 4 particles (a braced quadrilateral), in-plane springs on all pairs
PLANAR = """
name: quad_{frame}
bodies:
  - name: quad
    lumped:
      masses: [1.0, 1.5, 0.8, 1.2]
      positions: [[0.1, 0.0], [1.0, 0.1], [1.1, 0.9], [0.0, 1.0]]
      names: [a, b, c, d]
      springs: [[a, b, 300], [b, c, 250], [c, d, 320], [d, a, 280], [a, c, 150], [b, d, 170]]
      {extra}
    frame: {frame}
planar: true
outputs:
{outputs}
simulation: {{t_end: 4.0, n_output: 41, integrator: idas, rtol: 1.0e-11, atol: 1.0e-13}}
"""
NAMES = "abcd"
CLAMP = "clamps: {a: xy, b: y}"        # 3 in-plane DOFs: a frame fixed to particles a and b
FRAMES = {  # frame label -> (frame, source options)
    "attached": ("attached", CLAMP),
    "centroidal": ("centroidal", CLAMP),
    "buckens": ("buckens", ""),
    "tisserand": ("tisserand", ""),
    "free_modes": ("free_modes", ""),
}


def _scene(frame, extra=""):
    outs = "\n".join(f"  {p}_{a}: {{kind: position, point: {p}, component: {a}}}" for p in NAMES for a in "xy")
    return parse_scene(PLANAR.format(frame=frame, extra=extra, outputs=outs), ".")


def _velocities(scale):
    """Particle velocities: a drift plus `scale` times (a spin and a deformation-rate field).

    The spin is scaled too: its centrifugal load deforms the body, and every
    deformation must be O(scale) for the second-order test to mean anything.
    """
    src = prepare(_scene("attached")).body
    r = src.nodes[:, :2]
    m = np.diag(src.mass_form)
    rc = (m[:, None] * r).sum(0) / m.sum()
    rigid = np.array([0.2, -0.1]), 2.0 * np.c_[-(r[:, 1] - rc[1]), r[:, 0] - rc[0]]
    d = np.array([[0.3, -0.2], [0.5, 0.6], [-0.4, 0.9], [-0.6, 0.1]])
    # remove the rigid part of d (mass-weighted): translation and rotation about rc
    d = d - (m[:, None] * d).sum(0) / m.sum()
    rr = r - rc
    I = (m * (rr ** 2).sum(1)).sum()
    wz = (m * (rr[:, 0] * d[:, 1] - rr[:, 1] * d[:, 0])).sum() / I
    d = d - wz * np.c_[-rr[:, 1], rr[:, 0]]
    return src.nodes, rigid[0] + scale * (rigid[1] + d)


MASSES = np.array([1.0, 1.5, 0.8, 1.2])     # the scene's, in the order of NAMES


def _initial_state(prep, src_nodes, vel):
    """x0 with eta = 0 and generalized velocities that reproduce particle velocities ``vel``: exactly
    with a complete basis; with truncated modes, the mass-weighted least-squares fit (the projection
    that keeps the momenta of the representable motion), and the residual says what is lost."""
    body = prep.body
    n = body.n_modes
    shift = src_nodes[0] - body.nodes[0]          # this frame's origin in source coordinates
    rows, rhs = [], []
    for k, nm in enumerate(NAMES):
        pt = body.points[nm]
        for a in range(2):  # v_a + (omega_z e_z x r)_a + sum_i psi_i,a etadot_i
            row = np.zeros(3 + n)
            row[a] = 1.0
            row[2] = -pt.position[1] if a == 0 else pt.position[0]
            row[3:] = pt.modes[:, a]
            rows.append(row)
            rhs.append(vel[k, a])
    Amat, b = np.array(rows), np.array(rhs)
    wt = np.repeat(np.sqrt(MASSES), 2)
    if prep.structure.constraint_axes:  # Tisserand at eta = 0: h = alpha_z . etadot = 0
        Amat = np.vstack([Amat, np.r_[0, 0, 0, prep.invariants.alpha[2]]])
        b = np.r_[b, 0.0]
        wt = np.r_[wt, 1.0]
    w = np.linalg.lstsq(wt[:, None] * Amat, wt * b, rcond=None)[0]
    return np.r_[shift[:2], 0.0, np.zeros(n), w], np.abs(Amat @ w - b).max()


def _run(label, scale, extra_modes=""):
    frame, opts = FRAMES[label]
    extra = "\n      ".join(s for s in (opts, extra_modes) if s)
    prep = prepare(_scene(frame, extra))
    src, vel = _velocities(scale)
    x0, fit = _initial_state(prep, src, vel)
    res = simulate_scene(prep, build(prep), x0=x0)
    return res.y, fit, prep, res


def elastic_amplitude(prep, res, modes):
    """max over time and particles of |sum_k psi_k eta_k(t)| over the given (0-based) modes: how far the
    deformation carried by those modes moves a particle relative to the frame."""
    eta = np.array([res.state(f"eta_{k + 1}") for k in modes])
    u = np.einsum("kt,kpa->tpa", eta, prep.body.modes[list(modes)])
    return np.linalg.norm(u, axis=2).max()


def second_order_bound(prep, res):
    """The size of the terms in which different frames' linear models differ (module docstring): of
    second order in the deformation u, u^2 / l (l the shortest distance between particles: the strain
    of a rotation of the deformation field by u / l), and, as a relative frequency change of order
    u / l, a phase error that grows by omega_max t: u^2 / l (1 + omega_max t_end)."""
    r = prep.body.nodes
    ell = min(np.linalg.norm(r[i] - r[j]) for i in range(len(r)) for j in range(i))
    u = elastic_amplitude(prep, res, range(prep.body.n_modes))
    om = 2 * np.pi * max(prep.body.frequencies_hz)
    return u ** 2 / ell * (1.0 + om * res.t[-1])


@pytest.fixture(scope="module")
def runs():
    return {(lab, s): _run(lab, s) for lab in FRAMES for s in (0.2, 0.05)}


def test_complete_basis_reproduces_the_initial_velocities(runs):
    for (lab, s), (_, fit, prep, _) in runs.items():
        assert prep.structure.n_modes == (6 if lab == "tisserand" else 5)
        assert fit < 1e-12, (lab, s, fit)


def test_change_of_elastic_coordinates_changes_nothing(runs):
    """free_modes is buckens with the elastic coordinates recombined: the same model exactly."""
    for s in (0.2, 0.05):
        ref = runs[("buckens", s)][0]
        err = np.abs(runs[("free_modes", s)][0] - ref).max()
        assert err < 1e-8, err


def test_frames_agree_to_second_order_in_the_deformation(runs):
    """Different frames differ by O(eps^2): shrinking the deformation 4x shrinks the difference >= ~16x."""
    for lab in ("attached", "centroidal", "tisserand"):
        d_big = np.abs(runs[(lab, 0.2)][0] - runs[("buckens", 0.2)][0]).max()
        d_small = np.abs(runs[(lab, 0.05)][0] - runs[("buckens", 0.05)][0]).max()
        ratio = d_big / d_small
        assert ratio > 12.0, (lab, d_big, d_small)  # at least second order (16 for pure eps^2)
        # and no larger than the second-order terms themselves (measured 7.9e-5 m and 2.8e-6 m for the
        # particle frames, 7e-8 m and 2e-9 m for Tisserand, against bounds of about 1e-3 and 6e-5 m)
        for s, d in ((0.2, d_big), (0.05, d_small)):
            _, _, prep, res = runs[("buckens", s)]
            assert d < second_order_bound(prep, res), (lab, s, d, second_order_bound(prep, res))


def test_initial_positions_agree(runs):
    ref = runs[("buckens", 0.2)][0][0]
    for (lab, s), (y, _, _, _) in runs.items():
        np.testing.assert_allclose(y[0], ref, atol=1e-12)


def test_truncated_modes_make_frames_differ(runs):
    """With 2 of 5 elastic modes the frames are different models. Each misses the motion of its three
    dropped modes (the initial velocities are projected onto what the basis can carry), so its error
    against its own complete-basis run is about the displacement those modes carry in that run:
    between half and 1.5 times it, plus the second-order frame term (measured 2.2e-3 m against 2.0e-3 m
    for Buckens, 3.1e-3 m against 3.3e-3 m for the attached frame)."""
    y_trunc = {lab: _run(lab, 0.2, "modes: 2")[0] for lab in ("buckens", "attached")}
    for lab, y in y_trunc.items():
        _, _, prep, res = runs[(lab, 0.2)]                     # the same frame, complete basis
        dropped = elastic_amplitude(prep, res, range(2, 5))
        err = np.abs(y - runs[(lab, 0.2)][0]).max()
        assert 0.5 * dropped < err < 1.5 * dropped + second_order_bound(prep, res), (lab, err, dropped)
    # the two truncated models differ by their different dropped motions, at most the sum of their errors
    d_trunc = np.abs(y_trunc["attached"] - y_trunc["buckens"]).max()
    errs = [np.abs(y_trunc[lab] - runs[(lab, 0.2)][0]).max() for lab in y_trunc]
    frames = np.abs(runs[("attached", 0.2)][0] - runs[("buckens", 0.2)][0]).max()
    assert d_trunc <= sum(errs) + frames
    assert d_trunc > 0.1 * max(errs)                          # they are not the same model
