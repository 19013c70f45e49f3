"""`symflex fmu`: the FMU validates, and FMPy (an independent FMI importer) simulating it reproduces
symflex's own RK4 run; its parameters change the model like the scene's parameters do. Model Exchange,
inputs, directional derivatives and FMU states: tests/test_fmu_me.py."""

import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from symflex.cli import main
from symflex.fmu import fmu_variables
from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import load_scene, parse_scene
from symflex.simulate import Options

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _fmu(example, tmp_path, text=None):
    path = ROOT / "examples" / f"{example}.yaml"
    if text is not None:
        path = tmp_path / f"{example}.yaml"
        path.write_text(text)
    assert main(["fmu", str(path), "--out", str(tmp_path), "-q"]) == 0
    return tmp_path / f"{load_scene(path).name}.fmu"


def test_two_mass_fmu_validates_and_matches_symflex(tmp_path):
    fmu = _fmu("two_mass", tmp_path)
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    assert "modelDescription.xml" in names and any(n.startswith("binaries/") and n.endswith(".so") for n in names)
    sc = load_scene(ROOT / "examples" / "two_mass.yaml")
    dt = sc.simulation.t_end / (sc.simulation.n_output - 1)
    res = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", output_interval=dt, stop_time=sc.simulation.t_end)
    prep = prepare(sc)
    ref = simulate_scene(prep, build(prep), Options("rk", rk_steps=sc.simulation.rk_steps))
    assert len(res) == len(ref.t)
    np.testing.assert_allclose(res["time"], ref.t, atol=1e-12)
    for nm in ref.layout.y:
        y = ref.output(nm)
        np.testing.assert_allclose(res[nm], y, rtol=0, atol=1e-10 * max(1.0, np.abs(y).max()))
    # the same stepping as symflex's rk: energy drifts only by RK4's own error
    assert np.ptp(res["energy"]) < 1e-6 * abs(res["energy"][0])


def test_fmu_parameters_act_like_the_scene_parameters(tmp_path):
    """Setting p.param.Os (the spin-up's final hub speed) in the FMU gives the run of the scene with
    that value; the FMU's variables list every parameter-vector entry and the states."""
    text = (ROOT / "examples" / "spin_up_beam.yaml").read_text().replace("t_end: 20.0", "t_end: 4.0").replace(
        "n_output: 401", "n_output: 81").replace("name: spin_up_beam", "name: spin_up_fmu")
    fmu = _fmu("spin_up_fmu", tmp_path, text)
    names = fmu_variables(fmu)
    assert "p.param.Os" in names and "rk_max_step" in names and any(n.startswith("x.") for n in names)
    res = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", output_interval=0.05, stop_time=4.0,
                            start_values={"p.param.Os": 3.0})
    sc3 = parse_scene(text.replace("Os: 4.0", "Os: 3.0"), ROOT / "examples")
    prep = prepare(sc3)
    ref = simulate_scene(prep, build(prep), Options("rk", rk_steps=sc3.simulation.rk_steps))
    np.testing.assert_allclose(res["tip_deflection"], ref.output("tip_deflection"), rtol=0, atol=1e-12)
    sc4 = parse_scene(text, ROOT / "examples")
    prep4 = prepare(sc4)
    ref4 = simulate_scene(prep4, build(prep4), Options("rk", rk_steps=sc4.simulation.rk_steps))
    assert np.abs(ref4.output("tip_deflection") - ref.output("tip_deflection")).max() > 1e-3   # it matters


def test_fmu_without_states_is_refused(tmp_path):
    from symflex.codegen import BuildError
    from symflex.fmu import export_fmu
    # a rigid body on a prescribed motion has nothing to integrate
    rigid = """name: only_prescribed
bodies:
  - name: disk
    rigid: {mass: 1.0, inertia: [1, 1, 1]}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed, value: "t"}
outputs:
  e: {kind: energy}
simulation: {t_end: 1.0}
"""
    with pytest.raises(BuildError, match="no states"):
        export_fmu(parse_scene(rigid, ROOT / "examples"), tmp_path)


def test_fmu_variable_names_must_be_unique():
    """An output named like an input (or like rk_max_step) would make two FMU variables of one name:
    refused before anything is compiled, naming the variable."""
    from symflex.codegen import BuildError
    from symflex.fmu import model_description
    from symflex.model import FrozenEntry, Layout
    text = """name: clash
planar: true
inputs:
  tau: {unit: N m}
bodies:
  - name: hub
    rigid: {mass: 1.0, inertia: [0, 0, 0.25]}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], drive: force, value: tau}
outputs:
  tau: {kind: joint_rate, body: hub}
"""
    sc = parse_scene(text, ROOT / "examples")
    lay = Layout("multibody", ("hub.q", "hub.u"), ("d_hub.u",), ("hub.J0_zz",), ("tau",), 1, 1, 0, 0, None, ("tau",),
                 (FrozenEntry({"name": "tau", "unit": "N m", "min": None, "max": None, "description": ""}),))
    with pytest.raises(BuildError, match="two FMU variables are named 'tau'"):
        model_description("clash", sc, lay, [0.25], [0.0, 0.0], 0.01, "{0}", [0.0])
    sc = parse_scene(text.replace("  tau: {kind", "  rate: {kind"), ROOT / "examples")
    xml = model_description("clash", sc, replace(lay, y=("rate",)), [0.25], [0.0, 0.0], 0.01, "{0}", [0.0])
    assert 'name="tau"' in xml and 'causality="input"' in xml and 'unit="N.m"' in xml


def test_scene_units_in_fmi_form():
    from symflex.fmu import BASE_UNITS, fmi_unit
    assert [fmi_unit(u) for u in ("N m", "N*m", "kg m^2/s", "rad/s", "", "V")] == \
        ["N.m", "N.m", "kg.m2/s", "rad/s", None, "V"]
    # a torque and an energy have the same base units, a rate one second less than its coordinate
    assert BASE_UNITS["N.m"] == BASE_UNITS["J"] == {"kg": 1, "m": 2, "s": -2}
    assert BASE_UNITS["rad/s2"] == {"rad": 1, "s": -2}
