"""Control inputs u: the scene's ``inputs``, held or default, from Python and from the C loops.

The plant is a rigid rotor on a revolute joint (inertia J about the axis, no gravity) driven by
its input torque u: theta'' = u / J, a double integrator. Its references are closed forms,
independent of the code under test:

* u held per interval (a zero-order hold): theta is piecewise quadratic, and the exact
  discrete map over a hold of length h is x+ = Ad x + Bd u with Ad = [[1, h], [0, 1]],
  Bd = [h^2 / 2J, h / J] (classical RK4 integrates a quadratic exactly);
* the default u(t) = a sin(w t), evaluated continuously: theta = a (t - sin(w t)/w) / (J w);
* a sampled PD controller u_k = -kp theta_k - kd omega_k closes the loop through the same
  discrete map, iterated in numpy.
"""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from symflex.pipeline import build, prepare
from symflex.run import load_model, simulate_scene
from symflex.scene import SceneError, parse_scene
from symflex.simulate import Options, integrate

J = 0.25
A_SIN, W_SIN = 0.3, 2.0


def rotor(integrator="rk", extra_inputs="", value="tau"):
    return parse_scene(f"""
name: rotor
planar: true
inputs:
  tau: {{unit: N m, default: "{A_SIN} * sin({W_SIN} * t)", min: -5, max: 5}}
{extra_inputs}
bodies:
  - name: wheel
    rigid: {{mass: 2.0, inertia: [0, 0, {J}]}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: force, value: "{value}"}}
outputs:
  theta: {{kind: joint_coordinate, body: wheel}}
  omega: {{kind: joint_rate, body: wheel}}
simulation: {{t_end: 2.0, n_output: 41, integrator: {integrator}, rk_steps: 4, rtol: 1.0e-11, atol: 1.0e-13}}
""", ".")


@pytest.fixture(scope="module")
def built():
    prep = prepare(rotor())
    return prep, build(prep)


def _zoh(x0, U, h):
    xs = [np.asarray(x0, float)]
    for u in U:
        th, om = xs[-1]
        xs.append(np.array([th + h * om + h * h / (2 * J) * u, om + h / J * u]))
    return np.array(xs)


def test_scene_inputs_parsed():
    s = rotor()
    (inp,) = s.inputs
    assert (inp.name, inp.unit, inp.min, inp.max) == ("tau", "N m", -5.0, 5.0)


@pytest.mark.parametrize("block, message", [
    ("  t: 1.0", "inputs.t: input names must be identifiers"),
    ("  k: {unit: N, min: 2, max: 1}", "inputs.k: min must be below max"),
    ("  k: {default: 9, max: 1}", "inputs.k.default: must lie within"),
    ("  k: {dflt: 1}", "inputs.k.dflt: unknown key"),
    ("  k: {unit: \"N; rm -rf\"}", "inputs.k.unit: a unit is up to 32 characters"),
])
def test_bad_inputs_are_named(block, message):
    with pytest.raises(SceneError, match=message.replace("(", r"\(")):
        rotor(extra_inputs=block)


def test_input_may_not_shadow_a_parameter():
    text = "name: s\nparameters: {k: 1}\ninputs: {k: 2}\nbodies: [{name: b, rigid: {mass: 1}}]\n"
    with pytest.raises(SceneError, match="inputs.k: 'k' is already a parameter name"):
        parse_scene(text, ".")


def test_unknown_name_in_a_drive_lists_the_inputs():
    with pytest.raises(SceneError, match="tau"):
        rotor(value="torque")


def test_layout_and_signatures(built):
    prep, b = built
    lay = b.manifest.layout
    assert lay.u == ("tau",) and lay.u_entries[0]["unit"] == "N m"
    header = (b.directory / "rotor_model.h").read_text()
    # the C wrappers take u after x (and z), before p
    assert "int rotor_eval_ode(const double *t, const double *x, const double *u, const double *p," in header
    assert "int rotor_eval_mass(const double *t, const double *x, const double *u, const double *p," in header
    assert "#define ROTOR_NU 1" in header and "rotor_rk4_integrate_cb" in header


def test_held_samples_match_the_zero_order_hold(built):
    prep, b = built
    rng = np.random.default_rng(1)
    U = rng.uniform(-2, 2, (40, 1))
    x0 = np.array([0.1, -0.2])
    ref = _zoh(x0, U[:, 0], 0.05)
    for method in ("rk", "cvodes", "idas"):
        opt = Options(method, rtol=1e-11, atol=1e-13, rk_steps=4)
        r = simulate_scene(prep, b, opt, x0=x0, u=U)
        tol = 1e-12 if method == "rk" else 1e-8
        np.testing.assert_allclose(r.x, ref, atol=tol, err_msg=method)
        np.testing.assert_allclose(r.output("theta"), ref[:, 0], atol=tol)


def test_defaults_are_evaluated_continuously(built):
    prep, b = built
    t = np.linspace(0, 2, 41)
    theta = A_SIN * (t - np.sin(W_SIN * t) / W_SIN) / (J * W_SIN)
    for method, tol in (("idas", 1e-8), ("cvodes", 1e-8), ("rk", 1e-6)):
        r = simulate_scene(prep, b, Options(method, rtol=1e-11, atol=1e-13, rk_steps=20), x0=np.zeros(2))
        np.testing.assert_allclose(r.output("theta"), theta, atol=tol, err_msg=method)


def test_sampled_feedback_controller(built):
    prep, b = built
    kp, kd, h = 4.0, 1.5, 0.05
    x0 = np.array([1.0, 0.0])
    xs = [x0]
    for _ in range(40):      # the closed loop through the exact discrete map
        u = -kp * xs[-1][0] - kd * xs[-1][1]
        xs.append(_zoh(xs[-1], [u], h)[-1])
    ref = np.array(xs)
    for method in ("rk", "idas"):
        r = simulate_scene(prep, b, Options(method, rtol=1e-11, atol=1e-13, rk_steps=4), x0=x0,
                           u=lambda t, x: -kp * x[0] - kd * x[1])
        np.testing.assert_allclose(r.x, ref, atol=1e-12 if method == "rk" else 1e-7, err_msg=method)
    assert abs(ref[-1, 0]) < 0.2 * abs(ref[0, 0])     # the controller does settle the rotor


def test_bad_u_is_refused(built):
    prep, b = built
    with pytest.raises(ValueError, match="expected"):
        simulate_scene(prep, b, x0=np.zeros(2), u=np.zeros((3, 1)))
    with pytest.raises(ValueError, match="within"):
        simulate_scene(prep, b, x0=np.zeros(2), u=np.full((40, 1), 9.0))


def test_jacobian_in_u(built):
    """d(omega_dot)/du = 1/J, from the generated Jacobians of the DAE and of the ODE."""
    prep, b = built
    m = load_model(b)
    x, p = np.array([0.3, 0.1]), np.zeros(len(m.layout.p))
    from symflex.pipeline import parameter_vector
    p = parameter_vector(prep, m.layout)
    z = m.consistent_z(0.0, x, p, [0.7])
    assert z[0] == pytest.approx(0.7 / J, rel=1e-14)
    jd = m.function("dae").jacobian()(0.0, x, z, p, [0.7], 0, 0, 0, 0)
    names = m.function("dae").jacobian().name_out()
    alg_u = np.array(jd[names.index("jac_alg_u")])
    assert alg_u.ravel() == pytest.approx([-1.0])          # alg = J wdot - u
    jo = m.function("ode").jacobian()(0.0, x, [], p, [0.7], 0, 0, 0, 0)
    ode_u = np.array(jo[m.function("ode").jacobian().name_out().index("jac_ode_u")]).ravel()
    assert ode_u == pytest.approx([0.0, 1 / J], rel=1e-14)


C_MAIN = r"""
#include <stdio.h>
#include <math.h>
#include "rotor_model.h"
static int pd(double t, const double *x, double *u, void *user) {
  const double *k = (const double *)user; (void)t;
  u[0] = -k[0] * x[0] - k[1] * x[1];
  return 0;
}
int main(void) {
  double p[ROTOR_NP > 0 ? ROTOR_NP : 1], x0[2] = {1.0, 0.0}, out[80 * 2], u[80], k[2] = {4.0, 1.5};
  FILE *f = fopen("p.bin", "rb");
  long i;
  if (!f || fread(p, sizeof(double), ROTOR_NP, f) != ROTOR_NP) return 2;
  fclose(f);
  for (i = 0; i < 80; ++i) u[i] = 0.5;
  if (rotor_rk4_integrate_u(x0, 0.0, 0.025, 80, 1, u, p, out)) return 3;
  printf("%.17g %.17g\n", out[79 * 2], out[79 * 2 + 1]);
  if (rotor_rk4_integrate_cb(x0, 0.0, 0.025, 80, 1, pd, k, p, out)) return 4;
  printf("%.17g %.17g\n", out[79 * 2], out[79 * 2 + 1]);
  if (rotor_rk4_integrate(x0, 0.0, 0.025, 80, 1, p, out)) return 5;
  printf("%.17g %.17g\n", out[79 * 2], out[79 * 2 + 1]);
  return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_c_loops_take_u_from_an_array_and_a_callback(built, tmp_path):
    """The generated C loops, with no Python: held array, a PD callback per step, and the defaults."""
    prep, b = built
    from symflex.pipeline import parameter_vector
    m = load_model(b)
    p = parameter_vector(prep, m.layout)
    (tmp_path / "p.bin").write_bytes(np.asarray(p, float).tobytes())
    (tmp_path / "main.c").write_text(C_MAIN)
    d = b.directory
    exe = tmp_path / "main"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O1", "-I", str(d),
                    str(tmp_path / "main.c"), str(d / "rotor.c"), str(d / "rotor_model.c"), "-o", str(exe), "-lm"],
                   check=True)
    rows = [list(map(float, ln.split())) for ln in
            subprocess.run([str(exe)], cwd=tmp_path, check=True, capture_output=True, text=True).stdout.splitlines()]
    h = 0.025
    held = _zoh([1.0, 0.0], [0.5] * 80, h)[-1]
    xs = [np.array([1.0, 0.0])]
    for _ in range(80):
        xs.append(_zoh(xs[-1], [-4.0 * xs[-1][0] - 1.5 * xs[-1][1]], h)[-1])
    np.testing.assert_allclose(rows[0], held, atol=1e-12)
    np.testing.assert_allclose(rows[1], xs[-1], atol=1e-12)
    T = 2.0     # the default a sin(w t), continuous; RK4 at h = 0.025 is accurate to ~1e-8 here
    theta = 1.0 + A_SIN * (T - np.sin(W_SIN * T) / W_SIN) / (J * W_SIN)
    assert rows[2][0] == pytest.approx(theta, abs=1e-7)
