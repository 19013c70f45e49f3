"""`symflex fmu`, Model Exchange and inputs: FMPy (an independent FMI importer) integrates the FMU's
derivatives with its own solver (CVode) and gets closed forms and symflex's runs back; inputs,
units, directional derivatives and FMU states against closed forms; a PD controller closes the
loop through the input in Co-Simulation."""

import zipfile
from pathlib import Path

import numpy as np
import pytest

from symflex.fmu import export_fmu
from symflex.pipeline import build, prepare
from symflex.pipeline import parameter_vector
from symflex.run import consistent_x0, load_model, simulate_scene
from symflex.scene import load_scene, parse_scene
from symflex.simulate import Options, integrate

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Model, FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
J_HUB = 0.25
# A rigid hub (inertia J about its axis) turned by the input torque tau: theta'' = tau / J.
HUB = f"""name: fmu_hub
planar: true
inputs:
  tau: {{unit: N m, default: "0.5*cos(t)", min: -2, max: 2, description: hub torque}}
bodies:
  - name: hub
    rigid: {{mass: 1.0, inertia: [0, 0, {J_HUB}]}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: force, value: tau}}
outputs:
  angle: {{kind: joint_coordinate, body: hub}}
  rate: {{kind: joint_rate, body: hub}}
  energy: {{kind: energy}}
simulation: {{t_end: 2.0, n_output: 201, integrator: rk, rk_steps: 4}}
"""


@pytest.fixture(scope="module")
def hub_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("hub")
    return export_fmu(parse_scene(HUB, ROOT / "examples"), out)


def _open(fmu, tmp, kind="ModelExchange"):
    """An initialized FMPy instance of the FMU and its value references by name."""
    md = read_model_description(str(fmu))
    d = extract(str(fmu), unzipdir=str(tmp / f"x_{kind}"))
    cls, el = (FMU2Model, md.modelExchange) if kind == "ModelExchange" else (FMU2Slave, md.coSimulation)
    f = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=el.modelIdentifier, instanceName="test")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    if kind == "ModelExchange":
        f.newDiscreteStates()
        f.enterContinuousTimeMode()
    return f, md, {v.name: v.valueReference for v in md.modelVariables}


def test_hub_fmu_declares_both_interfaces_the_input_and_units(hub_fmu):
    assert validate_fmu(str(hub_fmu)) == []
    md = read_model_description(str(hub_fmu))
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "fmu_hub"
    assert md.modelExchange.providesDirectionalDerivative and md.coSimulation.canGetAndSetFMUstate
    v = {x.name: x for x in md.modelVariables}
    tau = v["tau"]
    assert (tau.causality, tau.unit, float(tau.min), float(tau.max)) == ("input", "N.m", -2.0, 2.0)
    assert float(tau.start) == pytest.approx(0.5)              # the default 0.5 cos(t) at t = 0
    assert "replaced by this input" in tau.description
    units = {n: v[n].unit for n in ("angle", "rate", "energy", "x.hub.q", "x.hub.u", "der(x.hub.u)")}
    assert units == {"angle": "rad", "rate": "rad/s", "energy": "J", "x.hub.q": "rad", "x.hub.u": "rad/s",
                     "der(x.hub.u)": "rad/s2"}
    # the structure of theta' = omega, omega' = tau / J
    deps = {d.variable.name: sorted(x.name for x in d.dependencies) for d in md.derivatives}
    assert deps == {"der(x.hub.q)": ["x.hub.u"], "der(x.hub.u)": ["tau"]}
    assert [d.variable.derivative.name for d in md.derivatives] == ["x.hub.q", "x.hub.u"]


def test_hub_model_exchange_follows_the_closed_form(hub_fmu):
    """A torque step 0.4 -> -0.2 N m at t = 1 (FMPy's input table; a repeated time is an input event;
    FMPy 0.3 sets inputs at communication points, so piecewise-constant inputs are exact):
    omega = tau t / J, theta = tau t^2 / (2 J) on each piece (CVode)."""
    inp = np.array([(0.0, 0.4), (1.0, 0.4), (1.0, -0.2), (2.0, -0.2)], dtype=[("time", float), ("tau", float)])
    res = fmpy.simulate_fmu(str(hub_fmu), fmi_type="ModelExchange", stop_time=2.0, output_interval=0.01,
                            relative_tolerance=1e-10, input=inp, record_events=False)
    t = res["time"]
    s = np.clip(t - 1.0, 0.0, None)
    rate = (0.4 * np.minimum(t, 1.0) - 0.2 * s) / J_HUB
    angle = (0.2 * np.minimum(t, 1.0)**2 + 0.4 * s - 0.1 * s**2) / J_HUB
    np.testing.assert_allclose(res["rate"], rate, rtol=0, atol=1e-8)
    np.testing.assert_allclose(res["angle"], angle, rtol=0, atol=1e-8)
    np.testing.assert_allclose(res["energy"], 0.5 * J_HUB * rate**2, rtol=0, atol=1e-8)


def test_hub_directional_derivatives_are_the_closed_form(hub_fmu, tmp_path):
    f, md, vr = _open(hub_fmu, tmp_path)
    f.setReal([vr["x.hub.q"], vr["x.hub.u"], vr["tau"]], [0.3, 1.5, 0.7])
    assert f.getReal([vr["der(x.hub.u)"]])[0] == pytest.approx(0.7 / J_HUB, rel=1e-14)
    dd = f.getDirectionalDerivative([vr["der(x.hub.q)"], vr["der(x.hub.u)"], vr["angle"], vr["rate"], vr["energy"]],
                                    [vr["tau"]], [1.0])
    np.testing.assert_allclose(dd, [0.0, 1 / J_HUB, 0.0, 0.0, 0.0], rtol=1e-14, atol=1e-14)
    # a combination of knowns: d = J_x (2, -1) + J_u 3
    dd = f.getDirectionalDerivative([vr["der(x.hub.q)"], vr["der(x.hub.u)"], vr["angle"], vr["energy"]],
                                    [vr["x.hub.q"], vr["x.hub.u"], vr["tau"]], [2.0, -1.0, 3.0])
    np.testing.assert_allclose(dd, [-1.0, 3 / J_HUB, 2.0, -J_HUB * 1.5], rtol=1e-14, atol=1e-14)
    with pytest.raises(FMICallException):     # a parameter is not a known of fmi2GetDirectionalDerivative
        f.getDirectionalDerivative([vr["der(x.hub.u)"]], [vr["p.hub.J0_zz"]], [1.0])
    with pytest.raises(FMICallException):     # inputs stay within their bounds
        f.setReal([vr["tau"]], [2.5])
    f.terminate()
    f.freeInstance()


def test_hub_fmu_state_restores_and_serializes(hub_fmu, tmp_path):
    f, md, vr = _open(hub_fmu, tmp_path, "CoSimulation")
    f.setReal([vr["tau"]], [0.3])
    for k in range(50):
        f.doStep(k * 0.01, 0.01)
    state = f.getFMUstate()
    blob = f.serializeFMUstate(state)
    f.setReal([vr["tau"]], [-0.6])
    for k in range(50, 100):
        f.doStep(k * 0.01, 0.01)
    first = f.getReal([vr["angle"], vr["rate"]])
    f.setFMUstate(state)
    assert f.getReal([vr["tau"]]) == [0.3]                       # the input is part of the state
    f.setReal([vr["tau"]], [-0.6])
    for k in range(50, 100):
        f.doStep(k * 0.01, 0.01)
    assert f.getReal([vr["angle"], vr["rate"]]) == first        # bit for bit
    f.setFMUstate(f.deSerializeFMUstate(blob))
    assert f.getReal([vr["rate"]])[0] == pytest.approx(0.3 * 0.5 / J_HUB, rel=1e-12)   # omega = tau t / J
    with pytest.raises(FMICallException):
        f.deSerializeFMUstate(blob[:-1])
    f.freeFMUstate(state)
    f.terminate()
    f.freeInstance()


def _pd_cosim(fmu, tmp, q, w, setpoint, kp, kd, dt, n, umax):
    """A PD controller in Python closing the loop through the FMU's input (Co-Simulation)."""
    f, md, vr = _open(fmu, tmp, "CoSimulation")
    (u_name,) = [v.name for v in md.modelVariables if v.causality == "input"]
    qs = []
    for k in range(n):
        th, om = f.getReal([vr[f"x.{q}"], vr[f"x.{w}"]])
        qs.append(th)
        f.setReal([vr[u_name]], [float(np.clip(kp * (setpoint - th) - kd * om, -umax, umax))])
        f.doStep(k * dt, dt)
    qs.append(f.getReal([vr[f"x.{q}"]])[0])
    rate = f.getReal([vr[f"x.{w}"]])[0]
    f.terminate()
    f.freeInstance()
    return np.array(qs), rate


def _pd_symflex(scene, q, w, setpoint, kp, kd, dt, n, umax, rk_steps):
    prep = prepare(scene)
    model = load_model(build(prep))
    p = parameter_vector(prep, model.layout)
    iq, iw = model.layout.x.index(q), model.layout.x.index(w)

    def controller(t, x):
        return [float(np.clip(kp * (setpoint - x[iq]) - kd * x[iw], -umax, umax))]
    r = integrate(model, consistent_x0(prep, model, p), p, np.arange(n + 1) * dt, Options("rk", rk_steps=rk_steps),
                  u=controller)
    return r.x[:, iq]


def test_hub_pd_controller_through_the_input_settles_and_is_symflex_feedback(hub_fmu, tmp_path):
    """J theta'' = kp (r - theta) - kd theta' (damping ratio 0.71, decay rate 2/s): theta -> r; the sampled
    loop is symflex's own feedback integration (held input, the same RK4 substeps)."""
    args = dict(q="hub.q", w="hub.u", setpoint=0.5, kp=2.0, kd=1.0, dt=0.01, n=1000, umax=2.0)
    qs, rate = _pd_cosim(hub_fmu, tmp_path, **args)
    assert abs(qs[-1] - 0.5) < 1e-6 and abs(rate) < 1e-6
    ref = _pd_symflex(parse_scene(HUB, ROOT / "examples"), rk_steps=4, **args)
    np.testing.assert_allclose(qs, ref, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_composed_model_exports_without_directional_derivatives(tmp_path):
    """A composed model has no generated jac_ode: the FMU says so (providesDirectionalDerivative false,
    the call fails) and still integrates (constant torque: theta = tau t^2 / (2 J))."""
    fmu = export_fmu(parse_scene(HUB.replace("simulation:", "build: {assembly: composed}\nsimulation:")
                                 .replace("name: fmu_hub", "name: fmu_hub_composed"), ROOT / "examples"), tmp_path)
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert not md.modelExchange.providesDirectionalDerivative and not md.coSimulation.providesDirectionalDerivative
    with zipfile.ZipFile(fmu) as z:      # no Jacobian sparsity: every unknown depends on every known
        assert b"dependencies=" not in z.read("modelDescription.xml")
    res = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=2.0, output_interval=0.01,
                            relative_tolerance=1e-10, start_values={"tau": 0.4}, record_events=False)
    np.testing.assert_allclose(res["angle"], 0.4 * res["time"]**2 / (2 * J_HUB), rtol=0, atol=1e-8)
    f, md, vr = _open(fmu, tmp_path)
    with pytest.raises(FMICallException):
        f.getDirectionalDerivative([vr["der(x.hub.u)"]], [vr["tau"]], [1.0])
    f.freeInstance()


def test_two_mass_directional_derivatives_match_differences(tmp_path):
    """The generated Jacobians (jac_ode, jac_outputs) against central differences of the FMU's own
    derivatives and outputs, at a state off the initial one."""
    fmu = export_fmu(load_scene(ROOT / "examples" / "two_mass.yaml"), tmp_path)
    assert validate_fmu(str(fmu)) == []
    f, md, vr = _open(fmu, tmp_path)
    xs = [v for v in md.modelVariables if v.name.startswith("x.")]
    ders = [d.variable.valueReference for d in md.derivatives]
    ys = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    x = np.array(f.getReal([v.valueReference for v in xs]))
    x += 0.05 * np.random.default_rng(1).standard_normal(len(x))
    v = np.random.default_rng(2).standard_normal(len(x))
    xr = [s.valueReference for s in xs]

    def values(xx):
        f.setReal(xr, list(xx))
        return np.array(f.getReal(ders + ys))
    f.setReal(xr, list(x))
    dd = np.array(f.getDirectionalDerivative(ders + ys, xr, list(v)))
    eps = 1e-6
    fd = (values(x + eps * v) - values(x - eps * v)) / (2 * eps)
    np.testing.assert_allclose(dd, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    f.terminate()
    f.freeInstance()


def _me_against_run(example, tmp_path, inp=None, names=None, rtol=1e-10):
    sc = load_scene(ROOT / "examples" / f"{example}.yaml")
    fmu = export_fmu(sc, tmp_path)
    assert validate_fmu(str(fmu)) == []
    prep = prepare(sc)
    ref = simulate_scene(prep, build(prep))             # the scene's own integrator (IDAS, rtol 1e-8)
    dt = sc.simulation.t_end / (sc.simulation.n_output - 1)
    res = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=sc.simulation.t_end, output_interval=dt,
                            relative_tolerance=rtol, input=inp, record_events=False)
    assert len(res) == len(ref.t)
    np.testing.assert_allclose(res["time"], ref.t, rtol=0, atol=1e-12)
    for nm in names or ref.layout.y:
        y = ref.output(nm)
        np.testing.assert_allclose(res[nm], y, rtol=0, atol=1e-6 * max(1.0, np.abs(y).max()), err_msg=nm)
    return res


@pytest.mark.slow
def test_spin_up_beam_model_exchange_matches_symflex_run(tmp_path):
    _me_against_run("spin_up_beam", tmp_path)


@pytest.mark.slow
def test_two_link_arm_model_exchange_with_the_torque_as_input_matches_symflex_run(tmp_path):
    """The bang-bang default of tau1 fed as FMPy's input table (steps as repeated times: input events)."""
    inp = np.array([(0.0, 0.2), (0.5, 0.2), (0.5, -0.2), (1.0, -0.2), (1.0, 0.0), (3.0, 0.0)],
                   dtype=[("time", float), ("tau1", float)])
    _me_against_run("two_link_arm", tmp_path, inp)


@pytest.mark.slow
def test_two_link_arm_pd_controller_settles_theta1(tmp_path):
    sc = load_scene(ROOT / "examples" / "two_link_arm.yaml")
    fmu = export_fmu(sc, tmp_path)
    args = dict(q="hub1.q", w="hub1.u", setpoint=0.3, kp=2.0, kd=1.5, dt=0.01, n=1500, umax=10.0)
    qs, rate = _pd_cosim(fmu, tmp_path, **args)
    assert abs(qs[-1] - 0.3) < 1e-3 and abs(rate) < 1e-2
    ref = _pd_symflex(sc, rk_steps=sc.simulation.rk_steps, **args)
    np.testing.assert_allclose(qs, ref, rtol=0, atol=1e-10)


@pytest.mark.slow
def test_slider_crank_model_exchange_keeps_the_loop_closed(tmp_path):
    """The closed loop as an ODE (Baumgarte-stabilised KKT solve inside the derivatives): CVode keeps
    the drift below 1e-8 m (docs/multibody.md) and reproduces the kinematics and the energy."""
    res = _me_against_run("flexible_slider_crank", tmp_path,
                          names=["slider_x", "rod_midspan_deflection", "crank_angle", "energy"])
    assert np.abs(res["constraint_drift"]).max() < 1e-8
