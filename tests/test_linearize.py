"""``symflex linearize``: A, B, C, D about an operating point, against references independent of the code.

* the spin-up beam with its hub at rest (t = 0: Omega = Omega' = 0) is a clamped-free Euler-Bernoulli
  beam: omega_k = b_k^2 sqrt(EI / (rho A L^4)), with b_k the roots of 1 + cos b cosh b = 0 (computed
  here); the rotating cantilever at lambda = 6 has Wright et al.'s (1982) published frequencies;
* the two-link arm about rest, driven by a small step du of its input tau1: the deviation of the
  nonlinear simulation from the nominal run against the linear response
  dx(t) = int_0^t exp(A s) ds B du (a matrix exponential of the augmented matrix [[A, B du], [0, 0]]);
* A, B, C and D against this file's own central differences of the compiled ``ode`` and ``outputs``;
* the three routes of A and B (``jac_ode``; ``jac_dae`` through the implicit function theorem; central
  differences) agree, and the composed model (the O(N) recursion) gives the inline model's matrices.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from scipy.linalg import expm
from scipy.optimize import brentq

from symflex.cli import main
from symflex.linear_model import linearize_built, read_linear, signal_names, state_matrices, to_control
from symflex.linearize import linear_modes
from symflex.pipeline import build, parameter_vector, prepare
from symflex.run import load_model, simulate_scene
from symflex.scene import load_scene, parse_scene
from symflex.simulate import Options, integrate

EX = Path(__file__).resolve().parent.parent / "examples"
ARM = EX / "two_link_arm.yaml"
SPIN = EX / "spin_up_beam.yaml"


def clamped_free_roots(n):
    g = lambda b: np.cos(b) + 1.0 / np.cosh(b)               # noqa: E731  (1 + cos b cosh b = 0)
    return np.array([brentq(g, (k + 0.3) * np.pi, (k + 0.8) * np.pi) for k in range(n)])


def central(fun, v, h=1e-5):
    """This file's own central differences (step h max(1, |v_j|))."""
    cols = []
    for j in range(v.size):
        s = h * max(1.0, abs(v[j]))
        e = np.zeros_like(v)
        e[j] = s
        cols.append((np.array(fun(v + e)).ravel() - np.array(fun(v - e)).ravel()) / (2 * s))
    return np.column_stack(cols)


@pytest.fixture(scope="module")
def arm():
    prep = prepare(load_scene(ARM))          # the example as it is: its build is shared with test_multibody
    return prep, build(prep)


@pytest.fixture(scope="module")
def spin():
    prep = prepare(load_scene(SPIN))
    return prep, build(prep)


def test_the_reference_roots():
    assert clamped_free_roots(4) == pytest.approx([1.8751041, 4.6940911, 7.8547574, 10.9955407], rel=1e-7)


def test_spin_up_beam_with_the_hub_at_rest_has_the_euler_bernoulli_frequencies(spin):
    prep, b = spin
    lin = linearize_built(prep, b, time=0.0)
    L, E, rho, A, I = 8.0, 6.8952e10, 2766.67, 7.2968e-5, 8.2189e-9
    ref = clamped_free_roots(4) ** 2 * np.sqrt(E * I / (rho * A * L ** 4)) / (2 * np.pi)
    f, zeta = lin.oscillatory()
    print(f"spin-up beam at rest: linear model {f} Hz, Euler-Bernoulli {ref} Hz, worst {np.abs(f / ref - 1).max():.2g}")
    np.testing.assert_allclose(f, ref, rtol=1e-8)
    assert np.abs(zeta).max() < 1e-10                  # undamped
    assert lin.operating_point == "equilibrium" and lin.t_op == 0.0
    assert np.abs(lin.xdot_op).max() == 0.0
    assert lin.A.shape == (8, 8) and lin.B.shape == (8, 0) and lin.C.shape == (2, 8) and lin.D.shape == (2, 0)
    assert lin.output_units == ("m", "N m")
    # the hub torque needs the accelerations: an MX output function, its Jacobian by central differences
    assert lin.methods == {"A": "jac_ode", "B": "jac_ode", "C": "finite_difference", "D": "finite_difference"}


@pytest.mark.parametrize("scene", ["spin", "arm"])
def test_eigenvalues_give_the_frequencies_of_symflex_modes(scene, request):
    prep, b = request.getfixturevalue(scene)
    lin = linearize_built(prep, b)                       # analysis.time, else t_end: as `symflex modes`
    m = linear_modes(prep, b, prep.scene.analysis.time)
    f, zeta = lin.oscillatory()
    np.testing.assert_allclose(f, m.frequencies_hz, rtol=1e-10)
    np.testing.assert_allclose(lin.x_op, m.state, rtol=0, atol=1e-14)


def test_two_link_arm_step_response_is_the_nonlinear_one_at_small_amplitude(arm):
    """A torque step of 1e-3 N m (0.5 % of the scene's bang-bang amplitude) on tau1 about rest, over 1 s:
    the deviation of the nonlinear run from the nominal one within 1e-3 of each signal's range. The tip's
    x and the energy are stationary at the straight rest configuration (zero rows of C): their nonlinear
    deviation is of second order in du (the energy is the step's work, the tip's x quadruples with 2 du)."""
    prep, b = arm
    lin = linearize_built(prep, b)
    assert lin.t_op == 3.0 and lin.u_op.tolist() == [0.0]       # tau1's default after 1 s: 0, the arm at rest
    assert np.abs(lin.xdot_op).max() == 0.0
    model = load_model(b)
    p = parameter_vector(prep, model.layout)
    T = np.linspace(0.0, 1.0, 51)
    opts = Options("idas", rtol=1e-11, atol=1e-14)
    du = 1e-3
    nom = integrate(model, lin.x_op, p, T, opts, u=np.tile(lin.u_op, (len(T) - 1, 1)))
    run = integrate(model, lin.x_op, p, T, opts, u=np.tile(lin.u_op + du, (len(T) - 1, 1)))
    dx, dy = run.x - nom.x, run.y - nom.y
    n = lin.A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = lin.A, lin.B[:, 0] * du
    xl = np.array([expm(aug * t)[:n, n] for t in T])
    yl = xl @ lin.C.T + du * lin.D[:, 0]
    scale = np.abs(dx).max(axis=0)
    assert scale.min() > 0                                      # every state moves
    err = np.abs(dx - xl).max(axis=0) / scale
    print(f"two-link arm, step of {du:g} N m on tau1 over 1 s: linear vs nonlinear deviation, worst state "
          f"{lin.state_names[int(np.argmax(err))]} {err.max():.3g} of its range")
    assert err.max() < 1e-3
    first = [lin.output_names.index(k) for k in ("theta1", "theta2", "tip_y")]
    np.testing.assert_array_less(np.abs(dy - yl).max(axis=0)[first], 1e-3 * np.abs(dy).max(axis=0)[first])
    ix, ie, iy = (lin.output_names.index(k) for k in ("tip_x", "energy", "tip_y"))
    for i in (ix, ie):
        assert np.abs(lin.C[i]).max() < 1e-12 * np.abs(lin.C).max()
    # second order in du: the energy is the step's work du theta1; the tip's x moves 4 times as far for 2 du
    np.testing.assert_allclose(dy[:, ie], du * dy[:, lin.output_names.index("theta1")], rtol=1e-6, atol=1e-15)
    run2 = integrate(model, lin.x_op, p, T, opts, u=np.tile(lin.u_op + 2 * du, (len(T) - 1, 1)))
    assert np.abs(run2.y[-1, ix] - nom.y[-1, ix]) == pytest.approx(4 * np.abs(dy[-1, ix]), rel=1e-2)
    assert np.abs(run2.y[-1, iy] - nom.y[-1, iy]) == pytest.approx(2 * np.abs(dy[-1, iy]), rel=1e-2)


def test_matrices_against_central_differences_of_the_compiled_functions(arm):
    """About the run's state at t = 0.7 s (the arm swinging, tau1 = -0.2 N m): A, B from jac_ode, C, D from
    jac_outputs, each against central differences of the library's ode and outputs (relative 1e-6)."""
    prep, b = arm
    lin = linearize_built(prep, b, time=0.7, from_run=True)
    assert lin.methods == {"A": "jac_ode", "B": "jac_ode", "C": "jac_outputs", "D": "jac_outputs"}
    assert lin.operating_point == "run" and lin.u_op.tolist() == [-0.2]
    res = simulate_scene(prep, b)                 # x(0.7) of the scene's own run (its 0.01 s grid)
    k = int(np.argmin(np.abs(res.t - 0.7)))
    np.testing.assert_allclose(lin.x_op, res.x[k], rtol=0, atol=1e-6 * np.abs(res.x[k]).max())
    model = load_model(b)
    p = parameter_vector(prep, model.layout)
    t, x, u, z = lin.t_op, lin.x_op, lin.u_op, np.zeros(0)
    ode, out = model.function("ode"), model.function("outputs")
    np.testing.assert_allclose(lin.xdot_op, np.array(ode(t, x, z, p, u)[0]).ravel(), rtol=1e-14)
    assert np.abs(lin.xdot_op).max() > 1.0                       # not an equilibrium: the affine term
    refs = {"A": central(lambda v: ode(t, v, z, p, u)[0], x), "B": central(lambda v: ode(t, x, z, p, v)[0], u),
            "C": central(lambda v: out(t, v, p, u), x), "D": central(lambda v: out(t, x, p, v), u)}
    for key, ref in refs.items():
        got = getattr(lin, key)
        assert got.shape == ref.shape
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6 * max(np.abs(ref).max(), 1e-300), err_msg=key)
    assert np.abs(lin.B).max() > 0 and np.abs(lin.C).max() > 0


def test_the_three_routes_of_a_and_b_agree(arm):
    """jac_ode (the explicit form's Jacobian), jac_dae (the DAE's, through dz/dx = -alg_z^-1 alg_x) and
    central differences, at a moving state."""
    prep, b = arm
    lin = linearize_built(prep, b, time=0.7, from_run=True)
    model = load_model(b)
    p = parameter_vector(prep, model.layout)
    got = {m: state_matrices(model, b.manifest, lin.t_op, lin.x_op, p, lin.u_op, m)
           for m in ("jac_ode", "jac_dae", "finite_difference")}
    for m, (A, B, used) in got.items():
        assert used == m
        np.testing.assert_allclose(A, lin.A, rtol=1e-7, atol=1e-9 * np.abs(lin.A).max(), err_msg=m)
        np.testing.assert_allclose(B, lin.B, rtol=1e-7, atol=1e-9 * np.abs(lin.B).max(), err_msg=m)
    with pytest.raises(ValueError, match="method must be"):
        state_matrices(model, b.manifest, 0.0, lin.x_op, p, lin.u_op, "exact")


def test_cli_writes_npz_and_mat_with_names_and_units(arm, tmp_path, capsys):
    assert main(["linearize", str(ARM), "--out", str(tmp_path), "-q"]) == 0
    text = capsys.readouterr().out
    assert "12 states, 1 inputs, 5 outputs" in text and "equilibrium at t = 3 s" in text
    assert "A, B from jac_ode; C, D from jac_outputs" in text
    lin = read_linear(tmp_path / "linear.npz")
    ref = linearize_built(*arm)
    for k in "ABCD":
        np.testing.assert_array_equal(getattr(lin, k), getattr(ref, k))
    lay = load_model(arm[1]).layout
    assert lin.state_names == lay.x and lin.input_names == ("tau1",) and lin.output_names == lay.y
    assert lin.input_units == ("N m",)
    assert lin.state_units[lay.x.index("hub1.q")] == "rad" and lin.state_units[lay.x.index("hub2.u")] == "rad/s"
    assert lin.output_units == ("rad", "rad", "m", "m", "J")
    f, _ = lin.oscillatory()
    assert f"{f[0]: .9g} Hz" in text
    mat = scipy.io.loadmat(tmp_path / "linear.mat")
    np.testing.assert_array_equal(mat["A"], lin.A)
    np.testing.assert_array_equal(mat["D"], lin.D)
    assert [str(c[0][0]) for c in mat["state_names"]] == list(lay.x)
    assert [str(c[0][0]) for c in mat["output_units"]] == list(lin.output_units)
    assert str(mat["method_C"][0]) == "jac_outputs"
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]    # no temporaries left


def test_python_control_state_space(arm):
    control = pytest.importorskip("control")
    lin = linearize_built(*arm)
    sys_ = to_control(lin)
    assert isinstance(sys_, control.StateSpace)
    np.testing.assert_array_equal(sys_.A, lin.A)
    np.testing.assert_array_equal(sys_.B, lin.B)
    assert sys_.input_labels == ["tau1"] and sys_.output_labels == list(lin.output_names)
    assert sys_.state_labels[0] == "hub1_q"
    np.testing.assert_allclose(np.sort_complex(sys_.poles()), np.sort_complex(lin.eigenvalues), atol=1e-9)


def test_signal_names_stay_distinct():
    assert signal_names(["a.b", "a_b", "a.b_2", "c"]) == ["a_b", "a_b_2", "a_b_2_2", "c"]


def test_to_control_without_python_control_says_what_to_install(arm, monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(ImportError, match=r"symflex\[control\]"):
        to_control(linearize_built(*arm))


@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_a_bad_time_is_refused_before_the_build(value, tmp_path, capsys):
    assert main(["linearize", str(SPIN), "--out", str(tmp_path), "--time", value, "-q"]) == 2   # bad command line
    err = capsys.readouterr().err
    assert "--time must be a finite time >= 0 s" in err and value.replace("-1", "-1.0") in err
    assert not (tmp_path / "linear.npz").exists()


@pytest.mark.slow   # a build of its own (10 to 25 s)
def test_composed_model_gives_the_inline_matrices(arm):
    """The two-link arm assembled as composed MX functions: A, B through the O(N) recursion's DAE Jacobian
    (jac_dae; no jac_ode), C, D by central differences (an MX output function), against the inline model."""
    text = ARM.read_text().replace("name: two_link_arm", "name: two_link_arm_composed") + \
        "build: {assembly: composed}\n"
    prep = prepare(parse_scene(text, EX))
    b = build(prep)
    inline = linearize_built(*arm, time=0.7, from_run=True)
    comp = linearize_built(prep, b, time=0.7, from_run=True)
    assert comp.methods == {"A": "jac_dae", "B": "jac_dae", "C": "finite_difference", "D": "finite_difference"}
    model = load_model(b)
    p = parameter_vector(prep, model.layout)
    A, B, _ = state_matrices(model, b.manifest, inline.t_op, inline.x_op, p, inline.u_op)   # the same point
    np.testing.assert_allclose(A, inline.A, rtol=1e-8, atol=1e-10 * np.abs(inline.A).max())
    np.testing.assert_allclose(B, inline.B, rtol=1e-8, atol=1e-10 * np.abs(inline.B).max())
    np.testing.assert_allclose(comp.C, inline.C, rtol=1e-6, atol=1e-6 * np.abs(inline.C).max())
    np.testing.assert_allclose(comp.x_op, inline.x_op, rtol=0, atol=1e-7)


@pytest.mark.slow   # the 10-mode rotating cantilever's build (about 25 s; shared with test_modes_cli)
def test_rotating_cantilever_at_lambda_6_has_the_published_frequencies():
    """Unit beam on a hub at constant speed lambda = 6 (analysis.time 1 s): Wright et al. (1982)."""
    prep = prepare(load_scene(EX / "rotating_cantilever_campbell.yaml"))
    lin = linearize_built(prep, build(prep))
    f, _ = lin.oscillatory()
    np.testing.assert_allclose(2 * np.pi * f[:3], [7.3604, 26.8091, 66.6840], rtol=1e-3)
