"""Lumped spring-mass bodies and the shared eigen-solver (symflex.bodies.modal).

References are built independently here: closed-form two-mass frequencies,
and stiffness matrices from central differences of the exact nonlinear spring
energy gradient, solved with scipy.linalg.eigh.
"""

import itertools

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from symflex.bodies.lumped import lumped_body
from symflex.bodies.modal import elastic_modes, rigid_body_modes


def fd_stiffness(positions, springs, h=1e-6):
    """Hessian of sum 1/2 k (|x_j - x_i| - L)^2 at the undeformed state, by
    central differences of the analytic gradient."""
    x0 = np.asarray(positions, float).ravel()

    def grad(x):
        X, X0 = x.reshape(-1, 3), x0.reshape(-1, 3)
        g = np.zeros_like(X)
        for i, j, k in springs:
            d = X[j] - X[i]
            l, L = np.linalg.norm(d), np.linalg.norm(X0[j] - X0[i])
            f = k * (l - L) * d / l
            g[j] += f
            g[i] -= f
        return g.ravel()

    n = x0.size
    K = np.zeros((n, n))
    for a in range(n):
        e = np.zeros(n)
        e[a] = h
        K[:, a] = (grad(x0 + e) - grad(x0 - e)) / (2 * h)
    return 0.5 * (K + K.T)


def reference_freqs(masses, K, free=None, tol=1e-6):
    M = np.kron(np.diag(masses), np.eye(3))
    free = np.arange(K.shape[0]) if free is None else np.asarray(free)
    lam = la.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)
    lam = lam[lam > tol * lam.max()]
    return np.sqrt(lam) / (2 * np.pi)


def test_two_mass_spring():
    m1, m2, k = 2.0, 3.0, 500.0
    e = np.array([1.0, 2.0, -2.0]) / 3.0
    r = np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3]]) + np.outer([0.0, 1.5], e)
    b = lumped_body("dumbbell", masses=[m1, m2], positions=r, springs=[(0, 1, k)])
    assert b.n_modes == 1
    w2 = k * (m1 + m2) / (m1 * m2)
    assert b.frequencies_hz[0] == pytest.approx(np.sqrt(w2) / (2 * np.pi), rel=1e-12)
    m = m1 + m2
    # mode shape proportional to (-m2, m1) along the axis, modal mass = m
    expected = np.array([-m2 * e, m1 * e]) / np.sqrt(m1 * m2)
    shape = b.modes[0]
    sign = np.sign(np.sum(shape * expected))
    np.testing.assert_allclose(sign * shape, expected, atol=1e-12)
    flat = shape.ravel()
    assert flat[np.argmax(np.abs(flat))] > 0
    assert np.einsum("p,pd,pd->", [m1, m2], shape, shape) == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(b.stiffness, [[m * w2]], rtol=1e-12)
    assert set(b.points) == {"p0", "p1"}
    np.testing.assert_allclose(b.points["p1"].modes, shape[1:2])
    np.testing.assert_allclose(b.points["p1"].rotations, 0.0)
    np.testing.assert_allclose(b.mass_form, np.diag([m1, m2]))


def random_network(seed=3, n=5):
    rng = np.random.default_rng(seed)
    masses = rng.uniform(0.5, 2.0, n)
    pos = rng.uniform(-1.0, 1.0, (n, 3))
    springs = [(i, j, float(rng.uniform(50.0, 500.0))) for i, j in itertools.combinations(range(n), 2)]
    return masses, pos, springs


def test_random_network_matches_brute_force():
    masses, pos, springs = random_network()
    names = ["a", "b", "c", "d", "e"]
    named = [(names[i], j, k) if s % 2 else (i, names[j], k) for s, (i, j, k) in enumerate(springs)]
    b = lumped_body("net", masses=masses, positions=pos, springs=named, node_names=names)
    ref = reference_freqs(masses, fd_stiffness(pos, springs))
    assert b.n_modes == 15 - 6 == ref.size
    np.testing.assert_allclose(b.frequencies_hz, ref, rtol=1e-6)
    m = masses.sum()
    Mq = np.einsum("p,ipd,jpd->ij", masses, b.modes, b.modes)
    np.testing.assert_allclose(Mq, m * np.eye(b.n_modes), atol=1e-10 * m)
    np.testing.assert_allclose(b.stiffness, np.diag(m * (2 * np.pi * b.frequencies_hz) ** 2), rtol=1e-9, atol=1e-8)
    assert list(b.points) == names
    # n_modes keeps the lowest ones
    b3 = lumped_body("net", masses=masses, positions=pos, springs=springs, n_modes=3)
    np.testing.assert_allclose(b3.frequencies_hz, ref[:3], rtol=1e-6)
    # elastic modes are mass-orthogonal to the rigid-body modes
    R = rigid_body_modes(pos)
    Phi = b.modes.reshape(b.n_modes, -1).T
    np.testing.assert_allclose(R.T @ np.kron(np.diag(masses), np.eye(3)) @ Phi, 0.0, atol=1e-9)


def tetrahedron():
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.3, 0.9, 0.0], [0.4, 0.3, 0.8]])
    springs = [(i, j, 100.0 + 10 * (i + 2 * j)) for i, j in itertools.combinations(range(4), 2)]
    return np.array([1.0, 1.5, 0.7, 1.2]), pos, springs


def test_tetrahedron_free_and_321_clamp():
    masses, pos, springs = tetrahedron()
    free = lumped_body("tet", masses=masses, positions=pos, springs=springs)
    assert free.n_modes == 6
    clamps = {0: ["x", "y", "z"], "p1": "yz", 2: ["z"]}
    cl = lumped_body("tet", masses=masses, positions=pos, springs=springs, clamps=clamps)
    assert cl.n_modes == 6  # the 3-2-1 clamp removes exactly the 6 rigid modes
    K = fd_stiffness(pos, springs)
    fixed = [0, 1, 2, 4, 5, 8]
    ref = reference_freqs(masses, K, np.setdiff1d(np.arange(12), fixed), tol=1e-12)
    assert ref.size == 6
    np.testing.assert_allclose(cl.frequencies_hz, ref, rtol=1e-6)
    np.testing.assert_allclose(free.frequencies_hz, reference_freqs(masses, K), rtol=1e-6)
    flat = cl.modes.reshape(6, -1)
    np.testing.assert_array_equal(flat[:, fixed], 0.0)
    # over-clamping a free body that still rotates: node 0 fixed only
    c0 = lumped_body("tet", masses=masses, positions=pos, springs=springs, clamps={0: "xyz"})
    assert c0.n_modes == 6


def test_planar_network_drops_out_of_plane_mechanisms():
    pos = [[0, 0], [1, 0], [1, 1], [0, 1]]
    springs = [(0, 1, 1e3), (1, 2, 1e3), (2, 3, 1e3), (3, 0, 1e3), (0, 2, 1e3), (1, 3, 1e3)]
    b = lumped_body("square", masses=[1, 1, 1, 1], positions=pos, springs=springs)
    assert b.n_modes == 8 - 3  # in-plane: 8 DOFs, 3 rigid; out-of-plane: all zero
    np.testing.assert_array_equal(b.nodes[:, 2], 0.0)
    np.testing.assert_allclose(b.modes[:, :, 2], 0.0, atol=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    (dict(masses=[1, 1, -1]), r"masses\[2\]: must be > 0, got -1"),
    (dict(springs=[(0, 3, 1.0)]), r"springs\[0\]: node 3 out of range 0..2"),
    (dict(springs=[(0, 1, 1.0), (1, 1, 1.0)]), r"springs\[1\]: connects node 'p1' to itself"),
    (dict(springs=[(0, "q", 1.0)]), r"springs\[0\]: unknown node 'q'"),
    (dict(springs=[(0, 1, 0.0)]), r"springs\[0\]: stiffness must be > 0"),
    (dict(springs=[(0, 1)]), r"springs\[0\]: expected \(i, j, k\)"),
    (dict(positions=[[0, 0, 0], [0, 0, 0], [1, 0, 0]]), r"springs\[0\]: zero length"),
    (dict(positions=[[0, 0, 0], [1, 0, 0]]), r"positions: expected shape \(3, 3\)"),
    (dict(clamps={"p7": "x"}), r"clamps\['p7'\]: unknown node"),
    (dict(clamps={0: ["w"]}), r"clamps\[0\]: unknown direction 'w'"),
    (dict(node_names=["a", "a", "b"]), r"node_names: duplicate"),
    (dict(springs=[]), r"body 'bad': no elastic modes"),
    (dict(n_modes=4), r"n_modes=4 requested but only 3 elastic modes exist"),
])
def test_lumped_errors(kwargs, message):
    args = dict(masses=[1.0, 2.0, 3.0], positions=[[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                springs=[(0, 1, 10.0), (1, 2, 10.0), (2, 0, 10.0)])
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        lumped_body("bad", **args)


def test_elastic_modes_input_checks():
    M, K = np.eye(3), np.array([[1.0, -1, 0], [-1, 2, -1], [0, -1, 1]])
    with pytest.raises(ValueError, match=r"K: expected 3x3 to match M, got 2x2"):
        elastic_modes(M, K[:2, :2])
    Ka = K.copy()
    Ka[0, 1] = -0.4
    with pytest.raises(ValueError, match=r"K: not symmetric \(max \|K-Kᵀ\|/max\|K\| = 0.3\)"):
        elastic_modes(M, Ka)
    with pytest.raises(ValueError, match=r"M: not symmetric"):
        elastic_modes(np.triu(np.ones((3, 3))), K)
    with pytest.raises(ValueError, match=r"M: must be a square matrix"):
        elastic_modes(np.ones((3, 2)), K)
    with pytest.raises(ValueError, match=r"M: negative diagonal entry M\[1,1\]"):
        elastic_modes(np.diag([1.0, -1.0, 1.0]), K)
    with pytest.raises(ValueError, match=r"M: not positive semi-definite"):
        elastic_modes(np.array([[1.0, 2, 0], [2, 1, 0], [0, 0, 1]]), K)
    with pytest.raises(ValueError, match=r"K: not positive semi-definite"):
        elastic_modes(M, np.array([[1.0, 2, 0], [2, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match=r"fixed_dofs: DOF out of range"):
        elastic_modes(M, K, fixed_dofs=[5])


def test_elastic_modes_scalar_chain_and_mass_singular():
    # free-free chain of scalar DOFs: one rigid mode, analytic spectrum
    n, k, m = 8, 3.0, 0.5
    K = k * (np.diag(np.r_[1, 2 * np.ones(n - 2), 1]) - np.eye(n, k=1) - np.eye(n, k=-1))
    f, Phi = elastic_modes(m * np.eye(n), K, total_mass=n * m)
    w = 2 * np.sqrt(k / m) * np.sin(np.arange(1, n) * np.pi / (2 * n))
    np.testing.assert_allclose(2 * np.pi * f, w, rtol=1e-12)
    np.testing.assert_allclose(Phi.T @ (m * Phi), n * m * np.eye(n - 1), atol=1e-12)
    # sign: a largest-magnitude entry is positive (symmetric modes have ties)
    assert np.all(Phi.max(axis=0) >= (1 - 1e-8) * np.abs(Phi).max(axis=0))
    # a massless DOF is condensed out statically: springs k1, k2 in series
    M0 = np.diag([2.0, 0.0])
    K0 = np.array([[5.0, -5.0], [-5.0, 5.0 + 20.0]])
    f0, Phi0 = elastic_modes(M0, K0, total_mass=2.0)
    keff = 5.0 * 20.0 / 25.0
    assert 2 * np.pi * f0[0] == pytest.approx(np.sqrt(keff / 2.0), rel=1e-12)
    assert Phi0[1, 0] == pytest.approx(Phi0[0, 0] * 5.0 / 25.0, rel=1e-12)


def test_elastic_modes_sparse_shift_invert_path():
    # 3-D lattice of springs, 2187 DOFs > 2000: eigsh with shift-invert
    nx = 9
    idx = np.arange(nx**3).reshape(nx, nx, nx)
    pos = np.stack(np.meshgrid(*(np.arange(nx),) * 3, indexing="ij"), -1).reshape(-1, 3).astype(float)
    pairs = []
    for off in itertools.product((-1, 0, 1), repeat=3):
        if off <= (0, 0, 0):
            continue
        a = idx[tuple(slice(max(0, -o), nx - max(0, o)) for o in off)]
        b = idx[tuple(slice(max(0, o), nx - max(0, -o)) for o in off)]
        pairs += list(zip(a.ravel(), b.ravel()))
    rows, cols, vals = [], [], []
    for i, j in pairs:
        e = (pos[j] - pos[i]) / np.linalg.norm(pos[j] - pos[i])
        blk = 100.0 * np.outer(e, e)
        for (p, q), s in (((i, i), 1), ((j, j), 1), ((i, j), -1), ((j, i), -1)):
            r, c = np.meshgrid(3 * p + np.arange(3), 3 * q + np.arange(3), indexing="ij")
            rows.append(r.ravel()), cols.append(c.ravel()), vals.append(s * blk.ravel())
    n = 3 * nx**3
    K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    masses = np.random.default_rng(1).uniform(0.5, 1.5, nx**3)
    M = sp.diags(np.repeat(masses, 3)).tocsr()
    f, Phi = elastic_modes(M, K, n_modes=5, total_mass=masses.sum())
    lam = la.eigh(K.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, 15])
    ref = np.sqrt(lam[lam > 1e-8 * lam.max()][:5]) / (2 * np.pi)
    assert np.sum(lam < 1e-8 * lam.max()) == 6
    np.testing.assert_allclose(f, ref, rtol=1e-9)
    np.testing.assert_allclose(Phi.T @ (M @ Phi), masses.sum() * np.eye(5), atol=1e-8 * masses.sum())
