"""Finite-element bodies (symflex.bodies.fe) against an independent beam model.

The test assembles its own planar Euler-Bernoulli frame (Hermite cubic
bending, linear axial bar, consistent mass; DOFs "xyrz" per node), writes it
to .npz and Matrix Market files, loads it through fe.py and compares with the
analytic cantilever and free-free beam frequencies and mode shape.
"""

import numpy as np
import pytest
import scipy.io as sio
import scipy.sparse as sp

from symflex.bodies.fe import fe_body, load_fe, parse_dof_layout
from symflex.bodies.lumped import lumped_body

L, EI, EA, RHOA = 1.0, 1.0, 1e4, 1.0  # slender: axial modes above the 3rd bending mode
CANTILEVER = (1.875104, 4.694091, 7.854757)
FREE_FREE = (4.730041, 7.853205, 10.995608)
NE = 40


def beam_frame(ne, length=L):
    """Sparse (M, K, nodes) of a planar beam on the x axis, DOFs (u, v, theta)."""
    h = length / ne
    kb = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                               [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    mb = RHOA * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                    [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    ka = EA / h * np.array([[1.0, -1.0], [-1.0, 1.0]])
    ma = RHOA * h / 6 * np.array([[2.0, 1.0], [1.0, 2.0]])
    rows, cols, kv, mv = [], [], [], []
    for e in range(ne):
        a, b = e, e + 1
        for dofs, ke, me in (([3 * a, 3 * b], ka, ma), ([3 * a + 1, 3 * a + 2, 3 * b + 1, 3 * b + 2], kb, mb)):
            r, c = np.meshgrid(dofs, dofs, indexing="ij")
            rows.append(r.ravel()), cols.append(c.ravel()), kv.append(ke.ravel()), mv.append(me.ravel())
    n = 3 * (ne + 1)
    ij = (np.concatenate(rows), np.concatenate(cols))
    K = sp.csr_matrix((np.concatenate(kv), ij), shape=(n, n))
    M = sp.csr_matrix((np.concatenate(mv), ij), shape=(n, n))
    nodes = np.column_stack([np.linspace(0.0, length, ne + 1), np.zeros(ne + 1), np.zeros(ne + 1)])
    return M, K, nodes


def analytic_hz(beta_l):
    return np.asarray(beta_l) ** 2 * np.sqrt(EI / (RHOA * L**4)) / (2 * np.pi)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fe")
    M, K, nodes = beam_frame(NE)
    np.savez(d / "beam.npz", M=M.toarray(), K=K.toarray(), nodes=nodes, dofs="xyrz")
    sio.mmwrite(d / "M.mtx", M, symmetry="symmetric")
    sio.mmwrite(d / "K.mtx", K)
    np.savetxt(d / "nodes.csv", nodes, delimiter=",", header="x,y,z")
    np.savetxt(d / "nodes.txt", nodes[:, :2])
    return d


def test_cantilever_from_npz(files):
    body = fe_body("beam", **load_fe(files / "beam.npz"), n_modes=3, clamped_nodes=[0], points={"tip": NE})
    err = body.frequencies_hz / analytic_hz(CANTILEVER) - 1
    assert np.max(np.abs(err)) < 1e-3
    assert np.max(np.abs(err)) < 1e-5  # actual: ~1e-7 with 40 elements
    m = RHOA * L
    assert body.mass_form.sum() == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(body.modal_mass, m * np.eye(3), atol=1e-12)
    w = 2 * np.pi * body.frequencies_hz
    # Phi^T K Phi in floating point: rounding ~ eps * max eigenvalue of the mesh
    np.testing.assert_allclose(body.stiffness, np.diag(m * w**2), rtol=1e-7, atol=1e-7 * body.stiffness.max())
    # first mode shape against the analytic cantilever shape
    b = CANTILEVER[0] / L
    x = body.nodes[:, 0]
    s = (np.cosh(b * L) + np.cos(b * L)) / (np.sinh(b * L) + np.sin(b * L))
    phi = np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x))
    dphi_l = b * (np.sinh(b * L) + np.sin(b * L) - s * (np.cosh(b * L) - np.cos(b * L)))
    v = body.modes[0, :, 1]
    a = v @ phi / (phi @ phi)
    assert np.linalg.norm(v - a * phi) / np.linalg.norm(v) < 1e-5
    np.testing.assert_allclose(body.modes[:, :, 2], 0.0)
    np.testing.assert_allclose(body.modes[:, 0, :], 0.0)  # clamped node
    tip = body.points["tip"]
    assert list(body.points) == ["tip"]
    np.testing.assert_allclose(tip.position, [L, 0, 0])
    np.testing.assert_allclose(tip.modes, body.modes[:, NE, :])
    np.testing.assert_allclose(tip.rotations[:, :2], 0.0)
    assert tip.rotations[0, 2] / tip.modes[0, 1] == pytest.approx(dphi_l / phi[-1], rel=1e-5)


def test_free_free_from_matrix_market(files):
    data = load_fe(files / "M.mtx", files / "K.mtx", files / "nodes.csv", dof_layout="xyrz")
    assert sp.issparse(data["mass"]) and data["dof_layout"] == "xyrz"
    body = fe_body("beam", **data, n_modes=3, points={f"n{i}": i for i in range(NE + 1)})
    err = body.frequencies_hz / analytic_hz(FREE_FREE) - 1
    assert np.max(np.abs(err)) < 1e-5  # actual: ~2e-7 with 40 elements
    np.testing.assert_allclose(body.modal_mass, np.eye(3), atol=1e-12)
    # sign convention: a largest-magnitude DOF of each mode is positive
    full = np.stack([np.stack([body.points[f"n{i}"].modes[:, 0], body.points[f"n{i}"].modes[:, 1],
                               body.points[f"n{i}"].rotations[:, 2]], -1) for i in range(NE + 1)], 1)
    full = full.reshape(3, -1)
    assert np.all(full.max(axis=1) >= (1 - 1e-8) * np.abs(full).max(axis=1))


def test_npz_and_matrix_market_agree(files):
    a = fe_body("a", **load_fe(files / "beam.npz"), n_modes=4, clamped_nodes=[0])
    b = fe_body("b", **load_fe([files / "M.mtx", files / "K.mtx", files / "nodes.txt"], dof_layout="xyrz"),
                n_modes=4, clamped_nodes=[0])
    np.testing.assert_allclose(a.frequencies_hz, b.frequencies_hz, rtol=1e-10)
    np.testing.assert_allclose(a.modes, b.modes, atol=1e-9)
    np.testing.assert_allclose(a.mass_form, b.mass_form, atol=1e-15)


def test_large_sparse_beam_uses_shift_invert():
    M, K, nodes = beam_frame(700)  # 2103 DOFs
    for clamp, ref in (([0], CANTILEVER), ([], FREE_FREE)):
        body = fe_body("long", mass=M, stiffness=K, nodes=nodes, dof_layout="xyrz", n_modes=3, clamped_nodes=clamp)
        assert np.max(np.abs(body.frequencies_hz / analytic_hz(ref) - 1)) < 1e-5


def test_six_dof_layout_and_rotations():
    # planar beam in (x, y, rz) plus decoupled stiff (z, rx, ry) DOFs
    M3, K3, nodes = beam_frame(20)
    N = nodes.shape[0]
    P = sp.lil_matrix((6 * N, 3 * N))
    for p in range(N):
        P[6 * p + 0, 3 * p], P[6 * p + 1, 3 * p + 1], P[6 * p + 5, 3 * p + 2] = 1, 1, 1
    other = sp.diags(np.tile([0.0, 0.0, 1.0, 1.0, 1.0, 0.0], N))
    M = P @ M3 @ P.T + 1e-3 * other
    K = P @ K3 @ P.T + 1e6 * other
    body = fe_body("b6", mass=M, stiffness=K, nodes=nodes, dof_layout="xyzrxryrz", n_modes=3,
                   clamped_nodes=[0], points={"tip": N - 1, "mid": 10})
    ref = fe_body("b3", mass=M3, stiffness=K3, nodes=nodes, dof_layout="xyrz", n_modes=3, clamped_nodes=[0],
                  points={"tip": N - 1})
    np.testing.assert_allclose(body.frequencies_hz, ref.frequencies_hz, rtol=1e-7)
    scale = np.sqrt(body.mass_form.sum() / ref.mass_form.sum())  # modal mass = total mass of each body
    np.testing.assert_allclose(body.points["tip"].rotations, scale * ref.points["tip"].rotations, atol=1e-6)
    np.testing.assert_allclose(body.points["tip"].rotations[:, :2], 0.0, atol=1e-12)
    # mass form: average over the three translational blocks (z block is 1e-3 I)
    Mx = M3.toarray()[0::3, 0::3]
    My = M3.toarray()[1::3, 1::3]
    np.testing.assert_allclose(body.mass_form, (Mx + My + 1e-3 * np.eye(N)) / 3, atol=1e-15)


def test_solid_layout_matches_lumped_network():
    rng = np.random.default_rng(7)
    masses, pos = rng.uniform(0.5, 2.0, 5), rng.uniform(-1, 1, (5, 3))
    springs = [(i, j, float(rng.uniform(10, 100))) for i in range(5) for j in range(i + 1, 5)]
    lump = lumped_body("l", masses=masses, positions=pos, springs=springs)
    K = np.zeros((15, 15))
    for i, j, k in springs:
        e = (pos[j] - pos[i]) / np.linalg.norm(pos[j] - pos[i])
        B = np.zeros(15)
        B[3 * i:3 * i + 3], B[3 * j:3 * j + 3] = -e, e
        K += k * np.outer(B, B)
    fe = fe_body("f", mass=np.kron(np.diag(masses), np.eye(3)), stiffness=K, nodes=pos, dof_layout="xyz",
                 n_modes=None)
    np.testing.assert_allclose(fe.frequencies_hz, lump.frequencies_hz, rtol=1e-9)
    np.testing.assert_allclose(fe.mass_form, np.diag(masses), atol=1e-15)
    np.testing.assert_allclose(np.abs(fe.modes), np.abs(lump.modes), atol=1e-8)
    assert fe.points == {}


def test_dof_layouts_and_inference(tmp_path):
    assert parse_dof_layout("xyzrxryrz") == ("x", "y", "z", "rx", "ry", "rz")
    assert parse_dof_layout("x y rz") == ("x", "y", "rz")
    assert parse_dof_layout(["X", "rz"]) == ("x", "rz")
    M, K, nodes = beam_frame(4)
    np.savez(tmp_path / "a.npz", M=M.toarray(), K=K.toarray(), nodes=nodes, dofs=np.array(["x", "y", "rz"]))
    np.savez(tmp_path / "b.npz", M=M.toarray(), K=K.toarray(), nodes=nodes, dofs=np.array(["xyrz"] * 5))
    np.savez(tmp_path / "c.npz", M=M.toarray(), K=K.toarray(), nodes=nodes)
    assert load_fe(tmp_path / "a.npz")["dof_layout"] == "xyrz"
    assert load_fe(tmp_path / "b.npz")["dof_layout"] == "xyrz"
    assert load_fe(tmp_path / "c.npz")["dof_layout"] == "xyz"  # 3 per node defaults to a solid
    assert load_fe(tmp_path / "c.npz", dof_layout="xyrz")["dof_layout"] == "xyrz"


@pytest.mark.parametrize("change, message", [
    (dict(stiffness="short"), r"K: expected 123x123 to match M, got 120x120"),
    (dict(mass="short"), r"M: expected 123x123 \(41 nodes x 3 DOFs 'xyrz'\), got 120x120"),
    (dict(stiffness="asym"), r"K: not symmetric \(max \|K-Kᵀ\|/max\|K\| = 0.3\)"),
    (dict(mass="negative"), r"M: negative diagonal entry M\[4,4\] = -1 \(negative mass\)"),
    (dict(mass="indefinite"), r"M: not positive semi-definite"),
    (dict(dof_layout="xyw"), r"dof_layout: unknown DOF letter 'w' in 'xyw'"),
    (dict(dof_layout="rz"), r"dof_layout: 'rz' has no translational DOF"),
    (dict(dof_layout="xyy"), r"dof_layout: repeated DOF \['y'\]"),
    (dict(clamped_nodes=[45]), r"clamped_nodes: node 45 out of range 0..40"),
    (dict(points={"tip": 41}), r"points\['tip'\]: node 41 out of range 0..40"),
    (dict(nodes="flat"), r"nodes: expected an \(N, 3\) or \(N, 2\) array"),
    (dict(n_modes=0), r"n_modes: must be a positive integer"),
])
def test_fe_errors(change, message):
    M, K, nodes = beam_frame(NE)
    M, K = M.toarray(), K.toarray()
    args = dict(mass=M, stiffness=K, nodes=nodes, dof_layout="xyrz", n_modes=3)
    kind = next(iter(change.values()))
    if change.get("stiffness") == "short":
        args["stiffness"] = K[:120, :120]
    elif change.get("mass") == "short":
        args["mass"] = M[:120, :120]
    elif kind == "asym":
        K = K.copy()
        i = np.unravel_index(np.argmax(np.abs(K)), K.shape)
        K[i[0], i[0] + 3] += 0.3 * np.abs(K).max()
        args["stiffness"] = K
    elif kind == "negative":
        M = M.copy()
        M[4, 4] = -1.0
        args["mass"] = M
    elif kind == "indefinite":
        M = M.copy()
        M[4, 7] = M[7, 4] = 10.0
        args["mass"] = M
    elif kind == "flat":
        args["nodes"] = nodes[:, 0]
    else:
        args.update(change)
    with pytest.raises(ValueError, match=message):
        fe_body("bad", **args)


def test_load_fe_errors(tmp_path):
    with pytest.raises(ValueError, match=r"expected one .npz path or \(M.mtx, K.mtx, nodes\) paths, got 2"):
        load_fe(tmp_path / "M.mtx", tmp_path / "K.mtx")
    np.savez(tmp_path / "x.npz", M=np.eye(6), nodes=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"missing array 'K'"):
        load_fe(tmp_path / "x.npz")
    np.savez(tmp_path / "y.npz", M=np.eye(8), K=np.eye(8), nodes=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"dofs: not given and cannot be inferred from 8 DOFs on 2 nodes"):
        load_fe(tmp_path / "y.npz")
    with pytest.raises(ValueError, match=r"cannot read"):
        load_fe(tmp_path / "none.mtx", tmp_path / "none.mtx", tmp_path / "none.txt")
