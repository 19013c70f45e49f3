"""The compiled kinetic energy of stiffened beams in 3-D against a particle sum over the deformed nodes.

Conservation of energy cannot tell a right T from a wrong one: any symmetric mass matrix derived from
some T conserves that T. Here the library's compiled ``kinetic_energy`` output (the generated C, not
the Python invariants) is evaluated at random 3-D states and compared with

    T_ref = sum_p 1/2 m_p |v + omega x r_p + dr_p/dt|^2 + 1/2 omega . C omega,
    r_p = x_p + sum psi_i eta_i + 1/2 sum psi2_ij eta_i eta_j (+ 1/24 sum psi4_ijkl eta^4),

the nodes' positions from the body's shapes (including the second- and fourth-order shapes), C the
cross-section inertia the axis nodes do not carry. The model keeps T through degree 2 (second order)
or degree 4 (fourth order) in (eta, etadot), v and omega counting as degree 0, so the difference must
shrink like eps^3 or eps^5 when the deformation (eta, etadot) is scaled by eps. A wrong or missing
invariant (J2's geometric part, S2; J3, G3, Me2, S4, J4) leaves a lower-order error: the ratio falls to
2^2 or 2^4 or less.
"""

import numpy as np
import pytest

from symflex.pipeline import build, parameter_vector, prepare
from symflex.run import load_model
from symflex.scene import parse_scene
from symflex.simulate import evaluate_outputs

SCENE = """
name: particles3d_order{order}
bodies:
  - name: beam
    beam: {{length: 2.0, E: 7.0e10, rho: 2700.0, A: 1.0e-4, Iy: 8.0e-10, Iz: 1.2e-9, ends: clamped-free,
           planes: {planes}, modes: 2, geometric_stiffening: true, stiffening_order: {order}}}
outputs:
  T: {{kind: kinetic_energy}}
build: {{optimization: -O0}}
"""
PLANES = {2: "[y, z]", 4: "[y]"}      # fourth order: one bending plane (docs/stiffening.md)


def particle_T(body, v, om, eta, etad):
    """T of the deformed nodes with the full displacement series of the body's shapes (no truncation)."""
    m = np.diag(body.mass_form)
    assert np.count_nonzero(body.mass_form - np.diag(m)) == 0          # a quadrature rule: point masses
    u = np.einsum("i,ipa->pa", eta, body.modes)
    dudeta = body.modes.copy()                                                    # du/deta_i
    if body.second_order is not None:
        u = u + 0.5 * np.einsum("i,j,ijpa->pa", eta, eta, body.second_order)
        dudeta = dudeta + np.einsum("j,ijpa->ipa", eta, body.second_order)
    if body.fourth_order is not None:
        u = u + np.einsum("i,j,k,l,ijklpa->pa", eta, eta, eta, eta, body.fourth_order) / 24.0
        dudeta = dudeta + np.einsum("j,k,l,ijklpa->ipa", eta, eta, eta, body.fourth_order) / 6.0
    r = body.nodes + u
    vel = v + np.cross(om, r) + np.einsum("i,ipa->pa", etad, dudeta)
    return 0.5 * np.einsum("p,pa,pa->", m, vel, vel) + 0.5 * om @ body.central_inertia @ om


def compiled_T(model, p, v, om, eta, etad, rng):
    """The library's kinetic_energy output at one state (random position and orientation: T must not
    depend on them)."""
    q = rng.normal(size=4)
    s = dict(zip(("quat_w", "quat_x", "quat_y", "quat_z"), q / np.linalg.norm(q)))
    s.update({f"R_{a}": c for a, c in zip("xyz", rng.normal(size=3))})
    s.update({f"v_{a}": c for a, c in zip("xyz", v)})
    s.update({f"omega_{a}": c for a, c in zip("xyz", om)})
    s.update({f"eta_{i + 1}": c for i, c in enumerate(eta)})
    s.update({f"etadot_{i + 1}": c for i, c in enumerate(etad)})
    x = np.array([s[nm] for nm in model.layout.x])
    return float(evaluate_outputs(model, np.zeros(1), x[None, :], p)[0, model.layout.y.index("T")])


# deformation scales: small enough for the leading neglected degree to dominate, large enough that the
# difference stays far above round-off (~1e-15 of T ~ 3 J)
EPS = {2: (0.04, 0.02, 0.01), 4: (0.08, 0.04, 0.02)}


@pytest.mark.parametrize("order, degree", [pytest.param(2, 2, marks=pytest.mark.slow), (4, 4)])   # 6 s each
def test_compiled_kinetic_energy_is_the_particle_sum_of_the_deformed_nodes(order, degree):
    prep = prepare(parse_scene(SCENE.format(order=order, planes=PLANES[order]), "."))
    body = prep.body
    assert body.second_order is not None and (body.fourth_order is not None) == (order == 4)
    model = load_model(build(prep))
    p = parameter_vector(prep, model.layout)
    n = body.n_modes
    linear = body.without_stiffening()
    rng = np.random.default_rng(11 + order)
    for trial in range(3):
        v, om = rng.normal(size=3), rng.normal(size=3)        # a 3-D frame motion (degree 0)
        # eps = 1: ~0.2 m tip deflection on 2 m, rates of the same size
        eta0, etad0 = rng.normal(size=n) * 0.1, rng.normal(size=n) * 0.3
        errs, errs_linear = [], []
        for eps in EPS[order]:
            eta, etad = eps * eta0, eps * etad0
            T_ref = particle_T(body, v, om, eta, etad)
            errs.append(abs(compiled_T(model, p, v, om, eta, etad, rng) - T_ref))
            # the first-order shapes alone (psi2, psi4 dropped): a degree-2 error
            errs_linear.append(abs(particle_T(linear, v, om, eta, etad) - T_ref))
        # the neglected terms are of degree >= degree + 1: halving eps divides the error by about
        # 2^(degree + 1); a missing term of degree `degree` would give 2^degree. The threshold is the
        # geometric mean of the two.
        ratio = errs[-2] / errs[-1]
        assert ratio > 2 ** (degree + 0.5), (trial, errs)
        assert errs[-1] > 1e3 * np.finfo(float).eps * T_ref       # a truncation error, not round-off
        # and the stiffened terms are really there: far below the error of the first-order shapes alone
        assert errs[-1] < 1e-2 * errs_linear[-1], (trial, errs, errs_linear)
