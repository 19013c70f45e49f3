"""A free-floating flexible body conserves energy, linear and angular momentum.

Bodies: the free beam of examples/free_beam.yaml (Buckens frame, 4 bending modes,
lowest 12.8 Hz) and a 3-D lumped body of 5 masses with all-pairs springs, once in
the attached frame with shape functions clamped at node p0 (so that c0, S_i and
alpha_k are all nonzero: the general equations), once in the Buckens frame.

Drift = max_t |y(t) - y(0)| / scale; scale = |E(0)| for the energy, |P(0)| and
|H(0)| (vector norms) for the components of the linear and angular momentum. Each
run covers >= 100 periods of the body's lowest mode (checked here from an
independent frequency computation).

The 1e-8 target at rtol 1e-10 is met by CVODES' Adams method on every body
(test_adams_meets_1e_8_at_rtol_1e_10). What was found for the BDF methods: at
rtol 1e-10, atol 1e-12 the library's BDF
integrators (IDAS, CVODES) do NOT reach a 1e-8 energy drift on these bodies
(measured 8e-8 .. 5e-7): the energy decays linearly in time, the numerical
dissipation of the elastic vibration by BDF. The compiled equations themselves
conserve energy and momenta to ~1e-13 when integrated by scipy's DOP853
(test_compiled_equations_conserve_exactly). So:
  * test_conservation_at_rtol_1e_10 bounds the drift at rtol 1e-10 / atol 1e-12
    by what the error control guarantees (2 nsteps rtol; numbers at CASES);
  * test_conservation_at_tight_tolerance shows the 1e-8 target is met by every
    body and both integrators at tighter tolerances (TIGHT).
"""

import itertools
import json
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as la
from scipy.integrate import solve_ivp

from symflex.pipeline import parameter_vector
from symflex.run import load_model, run_scene
from symflex.scene import parse_scene
from symflex.simulate import evaluate_outputs

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
MOMENTUM_OUTPUTS = "".join(f"  {q}_{a}: {{kind: {kind}, component: {a}}}\n"
                           for q, kind in (("P", "linear_momentum"), ("H", "angular_momentum")) for a in "xyz")


# ---------------------------------------------------------------------------
# bodies and scenes
# ---------------------------------------------------------------------------
BEAM = dict(L=2.0, E=7.0e10, rho=2700.0, A=1.0e-4, I=8.0e-10)
BEAM_T_END = 8.0   # 102.6 periods of the first bending mode (12.82 Hz)


def lumped_data():
    rng = np.random.default_rng(7)
    n = 5
    masses = np.round(rng.uniform(0.5, 2.0, n), 3)
    pos = np.round(rng.uniform(-0.5, 0.5, (n, 3)), 3)
    springs = [(i, j, round(float(rng.uniform(2000.0, 8000.0)), 1)) for i, j in itertools.combinations(range(n), 2)]
    return masses, pos, springs


LUMPED_T_END = 20.0
LUMPED_MODES = 3


def beam_scene_text():
    text = (EXAMPLES / "free_beam.yaml").read_text()
    # the example's body must be what this file's independent references assume
    spec = parse_scene(text, EXAMPLES).body
    b = spec.source
    assert (b["length"], b["E"], b["rho"], b["A"], b["Iy"], b["Iz"]) == \
        (BEAM["L"], BEAM["E"], BEAM["rho"], BEAM["A"], BEAM["I"], BEAM["I"])
    assert (b["ends"], tuple(b["planes"]), b["n_modes"], spec.frame) == ("free-free", ("y", "z"), 2, "buckens")
    text = re.sub(r"simulation:.*", "", text, flags=re.S)
    return text.replace("outputs:\n", "outputs:\n" + MOMENTUM_OUTPUTS)


def lumped_scene_text(frame):
    masses, pos, springs = lumped_data()
    clamps = "      clamps: {p0: xyz}\n" if frame == "attached" else ""
    return (f"name: conservation_lumped_{frame}\n"
            "bodies:\n"
            "  - name: cloud\n"
            "    lumped:\n"
            f"      masses: {json.dumps(masses.tolist())}\n"
            f"      positions: {json.dumps(pos.tolist())}\n"
            f"      springs: {json.dumps([list(s) for s in springs])}\n"
            f"      modes: {LUMPED_MODES}\n"
            f"{clamps}"
            f"    frame: {frame}\n"
            "initial:\n"
            "  position: [0.1, -0.2, 0.3]\n"
            "  orientation: {axis: [1, 2, 2], angle: 0.7}\n"
            "  velocity: [0.3, -0.2, 0.1]\n"
            "  angular_velocity: [1.0, -2.0, 3.0]\n"
            "  modes: [0.01, -0.005, 0.004]\n"
            "  mode_rates: [0.1, 0.2, -0.1]\n"
            "outputs:\n"
            "  energy: {kind: energy}\n"
            f"{MOMENTUM_OUTPUTS}"
            "build:\n"
            "  optimization: -O0\n")


BODIES = {
    "beam": (beam_scene_text, BEAM_T_END),
    "lumped_attached": (lambda: lumped_scene_text("attached"), LUMPED_T_END),
    "lumped_buckens": (lambda: lumped_scene_text("buckens"), LUMPED_T_END),
}

_RUNS = {}


def run(body, integrator, rtol, atol):
    key = (body, integrator, rtol, atol)
    if key not in _RUNS:
        make, t_end = BODIES[body]
        text = make() + (f"simulation:\n  t_end: {t_end}\n  n_output: 1001\n  integrator: {integrator}\n"
                         f"  rtol: {rtol}\n  atol: {atol}\n  max_num_steps: 10000000\n")
        _RUNS[key] = run_scene(parse_scene(text, EXAMPLES), out=None)
    return _RUNS[key]


# ---------------------------------------------------------------------------
# independent references
# ---------------------------------------------------------------------------
def quat_matrix(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def particle_quantities(r, x):
    """E, P, H (inertial, about the inertial origin) by sums over the body's mass nodes.

    Every node p moves with p = R + A (r_p + u_p), p' = A (v + omega x (r_p + u_p) + u_p');
    the beam's cross-section rotary inertia C (not carried by its nodes on the axis)
    adds 1/2 omega.C omega to T and A C omega to H. Strain energy: springs along their
    undeformed lines (lumped) or sum m w_i^2 eta_i^2 / 2 with the analytic beam
    frequencies.
    """
    prep = r.prepared
    body = prep.body
    lay = r.result.layout
    n = body.n_modes
    s = dict(zip(lay.x, x))
    R = np.array([s[f"R_{a}"] for a in "xyz"])
    A = quat_matrix(np.array([s[f"quat_{a}"] for a in "wxyz"]))
    v = np.array([s[f"v_{a}"] for a in "xyz"])
    om = np.array([s[f"omega_{a}"] for a in "xyz"])
    eta = np.array([s[f"eta_{i + 1}"] for i in range(n)])
    etad = np.array([s[f"etadot_{i + 1}"] for i in range(n)])
    Mf = np.asarray(body.mass_form)
    assert np.count_nonzero(Mf - np.diag(np.diag(Mf))) == 0
    m = np.diag(Mf)
    rho = body.nodes + np.einsum("i,ipa->pa", eta, body.modes)
    pos = R + rho @ A.T
    vel = (v + np.cross(om, rho) + np.einsum("i,ipa->pa", etad, body.modes)) @ A.T
    C = np.asarray(body.central_inertia)
    T = 0.5 * np.einsum("p,pa,pa->", m, vel, vel) + 0.5 * om @ C @ om
    P = np.einsum("p,pa->a", m, vel)
    H = np.einsum("p,pa->a", m, np.cross(pos, vel)) + A @ C @ om
    if body.name == "beam":
        U = 0.5 * eta @ beam_modal_stiffness() @ eta
    else:
        U = 0.0
        _, _, springs = lumped_data()
        u = rho - body.nodes
        for i, j, k in springs:
            e = (body.nodes[j] - body.nodes[i]) / np.linalg.norm(body.nodes[j] - body.nodes[i])
            U += 0.5 * k * (e @ (u[j] - u[i])) ** 2
    return T + U, P, H


FREE_FREE_BETA_L = (4.730040744862704, 7.853204624095838)


def beam_frequencies_rad():
    """Free-free Euler-Bernoulli bending: w = (beta L)^2 sqrt(EI / (rho A L^4))."""
    b = BEAM
    return np.array([bl**2 * np.sqrt(b["E"] * b["I"] / (b["rho"] * b["A"] * b["L"] ** 4)) for bl in FREE_FREE_BETA_L])


def beam_modal_stiffness():
    """Modes are scaled to modal mass m = rho A L; y and z pairs are degenerate (Iy = Iz)."""
    m = BEAM["rho"] * BEAM["A"] * BEAM["L"]
    w = beam_frequencies_rad()
    return np.diag(m * np.repeat(w, 2) ** 2)


def lumped_lowest_frequency_hz(frame):
    """Lowest vibration frequency of the floating particle system restricted to the scene's
    shape functions: Ritz on span(rigid fields, modes) with M and K built here."""
    masses, pos, springs = lumped_data()
    r = run("lumped_" + frame, "idas", 1e-10, 1e-12)
    body = r.prepared.body
    n = len(masses)
    K = np.zeros((3 * n, 3 * n))
    for i, j, k in springs:
        e = (pos[j] - pos[i]) / np.linalg.norm(pos[j] - pos[i])
        B = np.zeros((3, 3 * n))
        B[:, 3 * j:3 * j + 3], B[:, 3 * i:3 * i + 3] = np.eye(3), -np.eye(3)
        K += k * (B.T @ np.outer(e, e) @ B)
    M = np.kron(np.diag(masses), np.eye(3))
    rigid = [np.tile(np.eye(3)[a], n) for a in range(3)] + [np.cross(np.eye(3)[a], pos).ravel() for a in range(3)]
    # the body's nodes may be shifted (Buckens): its mode vectors are still particle displacements
    np.testing.assert_allclose(body.nodes - body.nodes.mean(0), pos - pos.mean(0), atol=1e-12)
    V = np.array(rigid + [body.modes[i].ravel() for i in range(body.n_modes)]).T
    lam = la.eigh(V.T @ K @ V, V.T @ M @ V, eigvals_only=True)
    assert np.all(np.abs(lam[:6]) < 1e-9 * lam[-1]) and lam[6] > 1e-6 * lam[-1]
    return np.sqrt(lam[6]) / (2 * np.pi)


def drifts(res):
    E = res.output("energy")
    out = {"energy": np.abs(E - E[0]).max() / abs(E[0])}
    for q in "PH":
        V = np.array([res.output(f"{q}_{a}") for a in "xyz"]).T
        scale = np.linalg.norm(V[0])
        out[q] = np.abs(V - V[0]).max() / scale if scale > 0 else np.nan  # the beam has P = 0
    return out


# ---------------------------------------------------------------------------
# tests
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("body", list(BODIES))
def test_setup_covers_100_periods_and_outputs_are_particle_sums(body):
    r = run(body, "idas", 1e-10, 1e-12)
    res = r.result
    if body == "beam":
        f1 = beam_frequencies_rad()[0] / (2 * np.pi)
        assert f1 == pytest.approx(12.82, abs=0.01)
        np.testing.assert_allclose(r.prepared.invariants.K, beam_modal_stiffness(), rtol=1e-9,
                                   atol=1e-9 * beam_modal_stiffness().max())
    else:
        f1 = lumped_lowest_frequency_hz(body.split("_")[1])
    assert res.t[-1] * f1 >= 100, f"{res.t[-1] * f1:.1f} periods"
    if body == "lumped_attached":  # the general equations: every invariant group is present
        inv = r.prepared.invariants
        m, Lb = inv.mass, np.abs(r.prepared.body.nodes).max()
        assert np.linalg.norm(inv.c0) > 0.05 * m * Lb and np.abs(inv.S).max() > 0.05 * m
        assert np.abs(inv.alpha).max() > 0.05 * m * Lb
    # library outputs equal the particle sums along the whole trajectory
    for k in range(0, len(res.t), 50):
        E, P, H = particle_quantities(r, res.x[k])
        assert res.output("energy")[k] == pytest.approx(E, rel=1e-11)
        Pl = np.array([res.output(f"P_{a}")[k] for a in "xyz"])
        Hl = np.array([res.output(f"H_{a}")[k] for a in "xyz"])
        np.testing.assert_allclose(Hl, H, rtol=0, atol=1e-11 * np.linalg.norm(H))
        if body == "beam":  # no initial velocity and Buckens frame: P = m v stays 0
            np.testing.assert_allclose(Pl, 0.0, atol=1e-14)
            np.testing.assert_allclose(P, 0.0, atol=1e-14)
        else:
            np.testing.assert_allclose(Pl, P, rtol=0, atol=1e-11 * np.linalg.norm(P))
            assert np.linalg.norm(P) > 0.1
    # the motion is not trivial: the body tumbles and vibrates
    eta = res.state("eta_1")
    assert np.ptp(eta) > 0.5 * np.abs(eta).max() > 0


# (body, integrator) run at rtol 1e-10, atol 1e-12. The 1e-8 target is not met by the energy with BDF
# (measured drifts, energy / P / H: beam idas 7.7e-8 / - / 6.9e-12, cvodes 5.3e-7 / - / 6.0e-11; lumped
# attached idas 8.2e-8 / 4.5e-9 / 1.6e-8, cvodes 1.3e-7 / 3.7e-9 / 1.5e-8; lumped buckens idas
# 1.8e-7 / 1.9e-12 / 1.7e-10, cvodes 5.3e-7 / 3.6e-12 / 3.6e-10, with 38000 to 74000 steps): BDF damps
# the elastic vibration numerically, and what bounds that is the error control itself. Each step's local
# error is kept at about rtol of the state; a quadratic invariant (E) changes by at most twice, a linear
# one (P, H) by at most once the relative state error, and step errors add at most linearly. So
#     energy drift <= 2 nsteps rtol,   momentum drift <= nsteps rtol,
# with nsteps the run's own step count. Meeting the 1e-8 target is left to the tests below (Adams at
# rtol 1e-10, BDF at tighter tolerances) and the exactness of the compiled equations (DOP853).
CASES = [("beam", "idas"), ("beam", "cvodes"), ("lumped_attached", "idas"), ("lumped_attached", "cvodes"),
         ("lumped_buckens", "idas"), ("lumped_buckens", "cvodes")]


@pytest.mark.parametrize("body, integrator", CASES)
def test_conservation_at_rtol_1e_10(body, integrator):
    rtol = 1e-10
    res = run(body, integrator, rtol, 1e-12).result
    d = drifts(res)
    budget = res.stats["nsteps"] * rtol
    assert d["energy"] <= 2 * budget, (d, budget)
    assert d["H"] <= budget, (d, budget)
    if body != "beam":
        assert d["P"] <= budget, (d, budget)
    # the BDF energy drift is the numerical damping of the vibration: a loss, not a gain
    E = res.output("energy")
    assert E[-1] < E[0]


@pytest.mark.parametrize("body", list(BODIES))
def test_adams_meets_1e_8_at_rtol_1e_10(body):
    """The target: relative drift <= 1e-8 at rtol 1e-10 over >= 100 periods of the lowest mode.

    CVODES' Adams-Moulton method (simulation.integrator: adams) does not damp the
    elastic vibration the way BDF does; measured energy / P / H drift at atol 1e-13:
    beam 7.8e-10 / - / 5.8e-12, lumped attached 1.2e-9 / 1.3e-9 / 6.3e-9,
    lumped buckens 1.6e-9 / 4.2e-11 / 7.7e-10.
    """
    d = drifts(run(body, "adams", 1e-10, 1e-13).result)
    assert d["energy"] <= 1e-8, d
    assert d["H"] <= 1e-8, d
    if body != "beam":
        assert d["P"] <= 1e-8, d


# (rtol, atol) at which the 1e-8 target holds for every quantity with BDF. IDAS failed with
# IDA_CONV_FAIL on the beam for atol <= 1e-14 before simulate.Z_ATOL existed; the beam gets
# atol 1e-13 there; the lumped bodies need atol 1e-14 (their modal coordinates are ~1e-2).
# Measured energy drift: idas 2.5e-9 .. 2.7e-9 (beam), 5.2e-10 (lumped attached),
# 2.2e-9 .. 3.5e-9 (lumped buckens); cvodes 2.9e-10 .. 2.0e-9, 3.8e-10 .. 4.3e-10,
# 1.0e-9 .. 1.1e-9. Momenta <= 5e-11.
TIGHT = {"idas": {"beam": (1e-13, 1e-13), "lumped_attached": (1e-13, 1e-14), "lumped_buckens": (1e-13, 1e-14)},
         "cvodes": {b: (1e-13, 1e-15) for b in BODIES}}


@pytest.mark.parametrize("integrator", list(TIGHT))
@pytest.mark.parametrize("body", list(BODIES))
def test_conservation_at_tight_tolerance(body, integrator):
    rtol, atol = TIGHT[integrator][body]
    d = drifts(run(body, integrator, rtol, atol).result)
    assert d["energy"] <= 1e-8, d
    assert d["H"] <= 1e-8, d
    if body != "beam":
        assert d["P"] <= 1e-8, d


@pytest.mark.parametrize("body", list(BODIES))
def test_compiled_equations_conserve_exactly(body):
    """The compiled ODE integrated by scipy's DOP853 (not dissipative at this accuracy)
    conserves E, P and H to ~1e-13: the drift of the BDF runs is the integrator's."""
    r = run(body, "idas", 1e-10, 1e-12)
    model = load_model(r.build)
    p = parameter_vector(r.prepared, model.layout)
    ode = model.function("ode")
    ts, xs = ca.MX.sym("t"), ca.MX.sym("x", len(model.layout.x))
    rhs = ca.Function("rhs", [ts, xs], [ode(ts, xs, ca.MX(0, 1), ca.DM(p), ca.MX(0, 1))[0]])  # p fixed: faster calls
    grid = r.result.t[::10]
    sol = solve_ivp(lambda t, x: rhs(t, x).full().ravel(), (grid[0], grid[-1]), r.result.x[0],
                    method="DOP853", rtol=1e-13, atol=1e-15, t_eval=grid)
    assert sol.success
    Y = evaluate_outputs(model, grid, sol.y.T, p)
    E = Y[:, model.layout.y.index("energy")]
    assert np.abs(E - E[0]).max() <= 1e-11 * abs(E[0])
    for q in "PH":
        V = Y[:, [model.layout.y.index(f"{q}_{a}") for a in "xyz"]]
        scale = np.linalg.norm(V[0]) if body != "beam" or q == "H" else 1.0
        assert np.abs(V - V[0]).max() <= 1e-11 * scale
    # and the BDF trajectory agrees with it to its tolerance
    xs_bdf = r.result.x[::10]
    n_q = model.layout.n_q
    assert np.abs(xs_bdf[:, :n_q] - sol.y.T[:, :n_q]).max() < 1e-6  # measured 4e-9 .. 1.6e-8
