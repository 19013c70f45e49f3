"""Inertia invariants and frame transforms of lumped bodies against brute-force particle sums.

Every reference here is computed from the particles directly (masses, positions,
mode vectors at the particles, the spring network assembled in this file); the only
things taken from symflex are the body it builds (its nodes and mode vectors are the
input data) and the quantities under test.
"""

import itertools

import numpy as np
import pytest
import scipy.linalg as la

from symflex.bodies.lumped import lumped_body
from symflex.frames import transform_body
from symflex.invariants import compute_invariants, kinetic_energy

SEEDS = (11, 12, 13, 14, 21)  # 4, 6, 7, 4 and 5 particles
I3 = np.eye(3)


def random_body_data(seed):
    """4..7 particles in 3-D, random masses, all-pairs springs (a rigid network)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 8))
    masses = rng.uniform(0.3, 3.0, n)
    pos = rng.uniform(-1.0, 1.0, (n, 3)) + rng.uniform(-2.0, 2.0, 3)  # origin away from the centroid
    springs = [(i, j, float(rng.uniform(50.0, 900.0))) for i, j in itertools.combinations(range(n), 2)]
    return masses, pos, springs


def spring_stiffness(pos, springs):
    """3N x 3N stiffness of linear springs along their undeformed lines (k e e^T blocks)."""
    n = len(pos)
    K = np.zeros((3 * n, 3 * n))
    for i, j, k in springs:
        e = (pos[j] - pos[i]) / np.linalg.norm(pos[j] - pos[i])
        B = np.zeros((3, 3 * n))
        B[:, 3 * j:3 * j + 3] = I3
        B[:, 3 * i:3 * i + 3] -= I3
        K += k * (B.T @ np.outer(e, e) @ B)
    return K


def cross_matrix(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def inertia_about_origin(masses, x):
    return sum(m * (xp @ xp * I3 - np.outer(xp, xp)) for m, xp in zip(masses, x))


def brute_force_T(masses, r, psi, v, om, eta, etad):
    """1/2 sum_p m_p |v + om x (r_p + u_p) + udot_p|^2 with u_p = sum_i psi_i(p) eta_i."""
    u = np.einsum("i,ipa->pa", eta, psi)
    ud = np.einsum("i,ipa->pa", etad, psi)
    vel = v + np.cross(om, r + u) + ud
    return 0.5 * float(np.einsum("p,pa,pa->", masses, vel, vel))


def bodies(seed):
    """The free-free body and one whose modes are clamped at node 0 (those carry rigid parts)."""
    masses, pos, springs = random_body_data(seed)
    free = lumped_body(f"b{seed}", masses=masses, positions=pos, springs=springs)
    clamped = lumped_body(f"c{seed}", masses=masses, positions=pos, springs=springs, clamps={0: "xyz"})
    return masses, pos, springs, free, clamped


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("which", ["free", "clamped"])
def test_kinetic_energy_equals_particle_sum(seed, which):
    masses, pos, springs, free, clamped = bodies(seed)
    body = free if which == "free" else clamped
    n = body.n_modes
    assert n == 3 * len(masses) - 6
    inv = compute_invariants(body)
    psi = np.asarray(body.modes)
    rng = np.random.default_rng(1000 + seed)
    for _ in range(20):
        v, om = rng.normal(size=3), rng.normal(size=3) * 3
        eta, etad = rng.normal(size=n) * 0.2, rng.normal(size=n)
        T_ref = brute_force_T(masses, body.nodes, psi, v, om, eta, etad)
        T = kinetic_energy(inv, v, om, eta, etad)
        assert T == pytest.approx(T_ref, rel=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("which", ["free", "clamped"])
def test_invariants_match_their_definitions(seed, which):
    masses, pos, springs, free, clamped = bodies(seed)
    body = free if which == "free" else clamped
    inv = compute_invariants(body)
    r, psi, m, n = body.nodes, np.asarray(body.modes), masses, body.n_modes
    np.testing.assert_array_equal(r, pos)  # lumped nodes are the given positions
    L = np.abs(r).max()
    P = np.abs(psi).max()
    M = m.sum()

    def close(a, b, scale):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * M * scale)

    assert inv.mass == pytest.approx(M, rel=1e-14)
    close(inv.c0, np.einsum("p,pa->a", m, r), L)
    S = np.array([np.einsum("p,pa->a", m, psi[i]) for i in range(n)]).T
    close(inv.S, S, P)
    close(inv.J0, sum(mp * (rp @ rp * I3 - np.outer(rp, rp)) for mp, rp in zip(m, r)), L * L)
    for i in range(n):
        J1 = sum(mp * (2 * rp @ pp * I3 - np.outer(rp, pp) - np.outer(pp, rp)) for mp, rp, pp in zip(m, r, psi[i]))
        close(inv.J1[i], J1, L * P)
        close(inv.alpha[:, i], sum(mp * np.cross(rp, pp) for mp, rp, pp in zip(m, r, psi[i])), L * P)
        for j in range(n):
            J2 = sum(mp * (a @ b * I3 - 0.5 * (np.outer(a, b) + np.outer(b, a)))
                     for mp, a, b in zip(m, psi[i], psi[j]))
            close(inv.J2[i, j], J2, P * P)
            close(inv.G[i, j], sum(mp * np.cross(a, b) for mp, a, b in zip(m, psi[i], psi[j])), P * P)
            close(inv.Me[i, j], sum(mp * a @ b for mp, a, b in zip(m, psi[i], psi[j])), P * P)
    # G antisymmetric (and so G_kk = 0), J2 symmetric in the mode indices
    np.testing.assert_allclose(inv.G, -inv.G.transpose(1, 0, 2), rtol=0, atol=1e-13 * M * P * P)
    np.testing.assert_allclose(inv.J2, inv.J2.transpose(1, 0, 2, 3), rtol=0, atol=1e-13 * M * P * P)
    # modal stiffness = Phi^T K Phi with the spring network assembled here
    Phi = psi.reshape(n, -1).T
    Kref = Phi.T @ spring_stiffness(pos, springs) @ Phi
    np.testing.assert_allclose(inv.K, Kref, rtol=0, atol=1e-11 * np.abs(Kref).max())
    # the modes of a clamped body vanish at the clamp; those of a free body carry no rigid part
    if which == "clamped":
        np.testing.assert_array_equal(psi[:, 0, :], 0.0)
        assert np.abs(inv.S).max() > 1e-3 * M * P  # clamped modes have a first moment
    else:
        close(inv.S, 0.0, P)  # elastic eigenvectors are mass-orthogonal to the rigid fields
        close(inv.alpha, 0.0, L * P)


@pytest.mark.parametrize("seed", SEEDS)
def test_J_of_eta_is_inertia_of_deformed_particles(seed):
    masses, pos, springs, free, clamped = bodies(seed)
    rng = np.random.default_rng(2000 + seed)
    for body in (free, clamped):
        inv = compute_invariants(body)
        n = body.n_modes
        psi = np.asarray(body.modes)
        for _ in range(5):
            eta = rng.normal(size=n) * 0.3
            J = inv.J0 + np.einsum("i,iab->ab", eta, inv.J1) + np.einsum("i,j,ijab->ab", eta, eta, inv.J2)
            x = body.nodes + np.einsum("i,ipa->pa", eta, psi)
            Jref = inertia_about_origin(masses, x)
            np.testing.assert_allclose(J, Jref, rtol=0, atol=1e-12 * np.abs(Jref).max())
            # c(eta) is the first moment and Gamma(eta) etadot the relative angular momentum
            np.testing.assert_allclose(inv.c0 + inv.S @ eta, np.einsum("p,pa->a", masses, x),
                                       rtol=0, atol=1e-12 * masses.sum() * np.abs(x).max())
            etad = rng.normal(size=n)
            Gam = inv.alpha + np.einsum("m,mka->ak", eta, inv.G)
            ud = np.einsum("i,ipa->pa", etad, psi)
            h = np.einsum("p,pa->a", masses, np.cross(x, ud))
            np.testing.assert_allclose(Gam @ etad, h, rtol=0, atol=1e-12 * np.abs(h).max())


def is_rigid_field(nodes, f, tol):
    """True if the field f (N, 3) is a + b x r at the nodes, by least squares."""
    A = np.vstack([np.hstack([I3, -cross_matrix(rp)]) for rp in nodes])  # b x r = -[r x] b
    coef, *_ = la.lstsq(A, f.ravel())
    return np.abs(A @ coef - f.ravel()).max() <= tol * max(np.abs(f).max(), 1.0)


FRAMES = ("attached", "centroidal", "buckens", "free_modes")


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("which", ["free", "clamped"])
@pytest.mark.parametrize("frame", FRAMES)
def test_frame_transforms(seed, which, frame):
    masses, pos, springs, free, clamped = bodies(seed)
    body = free if which == "free" else clamped
    out, axes = transform_body(body, frame)
    assert axes == ()
    inv = compute_invariants(out)
    M = masses.sum()
    L = np.abs(pos).max()
    P = np.abs(out.modes).max()
    r_cm = np.einsum("p,pa->a", masses, pos) / M
    if frame == "attached":
        np.testing.assert_array_equal(out.nodes, body.nodes)
        np.testing.assert_array_equal(out.modes, body.modes)
        assert np.linalg.norm(inv.c0) > 1e-2 * M * L  # this test's bodies sit away from the origin
    else:
        np.testing.assert_allclose(inv.c0, 0.0, atol=1e-12 * M * L)
        # the origin moved to the centre of mass: same particle positions relative to it
        np.testing.assert_allclose(out.nodes, pos - r_cm, rtol=0, atol=1e-13 * L)
        for k, pt in out.points.items():
            p = int(k[1:])
            np.testing.assert_allclose(pt.position, pos[p] - r_cm, rtol=0, atol=1e-13 * L)
            np.testing.assert_allclose(pt.modes, out.modes[:, p, :], rtol=0, atol=1e-13 * P)
    if frame in ("buckens", "free_modes"):
        np.testing.assert_allclose(inv.S, 0.0, atol=1e-12 * M * P)
        np.testing.assert_allclose(inv.alpha, 0.0, atol=1e-12 * M * L * P)
        # direct sums (not through compute_invariants)
        for i in range(out.n_modes):
            np.testing.assert_allclose(np.einsum("p,pa->a", masses, out.modes[i]), 0.0, atol=1e-12 * M * P)
            np.testing.assert_allclose(np.einsum("p,pa->a", masses, np.cross(out.nodes, out.modes[i])), 0.0,
                                       atol=1e-12 * M * L * P)
    if frame == "buckens":
        # Buckens modes differ from the source modes by a rigid field each
        for i in range(out.n_modes):
            assert is_rigid_field(out.nodes, out.modes[i] - body.modes[i], 1e-10)
    if frame in ("centroidal", "buckens"):
        # a rigid field carries no strain: the stiffness is that of the new mode vectors
        Phi = out.modes.reshape(out.n_modes, -1).T
        Kref = Phi.T @ spring_stiffness(out.nodes, springs) @ Phi
        np.testing.assert_allclose(inv.K, Kref, rtol=0, atol=1e-10 * np.abs(Kref).max())
    if frame == "free_modes":
        n = out.n_modes
        np.testing.assert_allclose(inv.Me, np.eye(n), rtol=0, atol=1e-10)
        np.testing.assert_allclose(inv.K - np.diag(np.diag(inv.K)), 0.0, atol=1e-9 * np.abs(inv.K).max())
        # all elastic modes kept: the Ritz frequencies are the free-free eigenfrequencies
        Kf = spring_stiffness(pos, springs)
        Mf = np.kron(np.diag(masses), I3)
        lam = la.eigh(Kf, Mf, eigvals_only=True)
        assert np.all(np.abs(lam[:6]) < 1e-9 * lam[-1])  # six rigid modes
        w_ref = np.sqrt(lam[6:])
        np.testing.assert_allclose(np.sqrt(np.diag(inv.K)), w_ref, rtol=1e-9)
        np.testing.assert_allclose(2 * np.pi * np.asarray(out.frequencies_hz), w_ref, rtol=1e-9)
        # mode vectors are eigenvectors of the particle system: K phi = w^2 M phi
        for i in range(n):
            phi = out.modes[i].ravel()
            res = Kf @ phi - w_ref[i] ** 2 * (Mf @ phi)
            assert np.abs(res).max() <= 1e-8 * np.abs(Kf @ phi).max()


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("frame", FRAMES)
def test_frames_describe_the_same_particle_kinetic_energy(seed, frame):
    """One physical motion expressed in each frame has the same kinetic energy.

    A particle velocity field in the span of rigid fields and (clamped) modes is
    decomposed by least squares in the target frame's basis: v + om x r + sum psi_i etadot_i
    (at eta = 0); then T from the invariants must equal 1/2 sum m |velocity|^2.
    """
    masses, pos, springs, free, clamped = bodies(seed)
    out, _ = transform_body(clamped, frame)
    inv = compute_invariants(out)
    n = out.n_modes
    rng = np.random.default_rng(3000 + seed)
    # a physical velocity field built from the source frame's basis
    vel = rng.normal(size=3) + np.cross(rng.normal(size=3), clamped.nodes) \
        + np.einsum("i,ipa->pa", rng.normal(size=n), clamped.modes)
    cols = [np.tile(I3[a], (len(masses), 1)).ravel() for a in range(3)]
    cols += [np.cross(I3[a], out.nodes).ravel() for a in range(3)]
    cols += [out.modes[i].ravel() for i in range(n)]
    A = np.array(cols).T
    coef, *_ = la.lstsq(A, vel.ravel())
    assert np.abs(A @ coef - vel.ravel()).max() < 1e-10 * np.abs(vel).max()  # complete basis
    T_ref = 0.5 * float(np.einsum("p,pa,pa->", masses, vel, vel))
    T = kinetic_energy(inv, coef[:3], coef[3:6], np.zeros(n), coef[6:])
    assert T == pytest.approx(T_ref, rel=1e-11)
