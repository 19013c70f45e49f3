"""Simulation: integrators agree, the quaternion stays unit, and a run writes its files."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from symflex.cli import main
from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene
from symflex.simulate import Options, SimulationError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def beam():
    text = (ROOT / "examples" / "free_beam.yaml").read_text().replace(
        "outputs:\n", "outputs:\n  qdrift: {kind: quaternion_drift}\n")
    prep = prepare(parse_scene(text, ROOT / "examples"))
    return prep, build(prep)


def test_integrators_agree(beam):
    prep, b = beam
    ref = simulate_scene(prep, b, Options("idas", 1e-10, 1e-12))
    i = ref.layout.y.index("tip_deflection_y")
    scale = np.abs(ref.y[:, i]).max()
    for opt, tol in ((Options("cvodes", 1e-10, 1e-12), 1e-5), (Options("adams", 1e-10, 1e-12), 1e-5),
                     (Options("rk", rk_steps=40), 1e-4)):   # fixed-step RK4, dt = 0.25 ms: a looser bound
        r = simulate_scene(prep, b, opt)
        assert np.abs(r.y[:, i] - ref.y[:, i]).max() < tol * scale, opt.method
        assert r.stats["method"] == opt.method


def test_quaternion_drift_is_controlled(beam):
    prep, b = beam
    r = simulate_scene(prep, b, Options("rk", rk_steps=10))   # no error control on |q|: only the drift term
    assert np.abs(r.output("qdrift")).max() < 1e-6
    q = r.x[:, [r.layout.x.index(f"quat_{a}") for a in "wxyz"]]
    assert np.ptp(q[:, 0]) > 0.5   # the body really tumbles


def test_rk_blow_up_is_reported():
    """Two masses, spring mode 24.5 rad/s, RK4 with a 1 s step: unstable, and said so."""
    text = (ROOT / "examples" / "two_mass.yaml").read_text().replace("n_output: 1001", "n_output: 11")
    prep = prepare(parse_scene(text, "."))
    with pytest.raises(SimulationError, match="rk_steps"):
        simulate_scene(prep, build(prep), Options("rk", rk_steps=1))


def test_run_writes_csv_summary_and_plot(tmp_path, capsys):
    assert main(["run", str(ROOT / "examples" / "two_mass.yaml"), "--out", str(tmp_path), "-q"]) == 0
    rows = list(csv.reader((tmp_path / "results.csv").open()))
    assert rows[0] == ["t [s]", "stretch [m]", "omega_z [rad/s]", "energy [J]", "angular_momentum_z [kg m^2/s]"]
    assert len(rows) == 1 + 1001 and float(rows[-1][0]) == pytest.approx(10.0)
    s = json.loads((tmp_path / "summary.json").read_text())
    for k in ("nsteps", "nfevals", "netfails", "wall_time_s"):
        assert k in s["integrator"]
    for k in ("prepare_s", "integrate_s", "total_s"):
        assert k in s["timings_s"]
    png = (tmp_path / "outputs.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    # the second run reuses the build
    assert main(["run", str(ROOT / "examples" / "two_mass.yaml"), "--out", str(tmp_path), "-q", "--no-plot"]) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["build"]["reused"] is True


def test_finite_difference_jacobians_give_the_same_motion(tmp_path):
    """build.jacobian: finite_difference leaves jac_* out of the library; IDAS/CVODES then use FD."""
    text = (ROOT / "examples" / "spin_up_beam.yaml").read_text() + "build: {jacobian: finite_difference}\n"
    p_fd = prepare(parse_scene(text, ROOT / "examples"))
    b_fd = build(p_fd, tmp_path)
    assert b_fd.manifest["jacobians"] == "finite_difference"
    assert not any(f["key"].startswith("jac_") for f in b_fd.manifest["functions"])
    p_sym = prepare(parse_scene(text.replace("finite_difference", "symbolic"), ROOT / "examples"))
    b_sym = build(p_sym, tmp_path)
    assert b_sym.manifest["jacobians"] == "symbolic"
    for m in ("idas", "cvodes"):
        a = simulate_scene(p_fd, b_fd, Options(m, 1e-8, 1e-10)).output("tip_deflection")
        c = simulate_scene(p_sym, b_sym, Options(m, 1e-8, 1e-10)).output("tip_deflection")
        assert np.abs(a - c).max() < 1e-6


def test_c_rk_loop_is_the_casadi_loop_over_the_same_step(beam, monkeypatch):
    """The library's C loop (<name>_rk4_integrate) and CasADi's mapaccum over the exported step give the
    same trajectory (to rounding), and runs use the C loop when the library has it."""
    import symflex.simulate as sim
    from symflex.run import load_model
    prep, b = beam
    opt = Options("rk", rk_steps=3)
    with_c = simulate_scene(prep, b, opt)
    assert load_model(b).cached("rk4_integrate", lambda: None) is not None
    fresh = sim.LoadedModel(b.library, b.manifest["name"], load_model(b).layout)
    monkeypatch.setattr(sim, "_c_driver", lambda library, symbol, held=False: None)
    from symflex.pipeline import parameter_vector
    from symflex.run import initial_x
    x0 = initial_x(prep.scene, fresh.layout)
    without = sim.integrate(fresh, x0, parameter_vector(prep, fresh.layout), with_c.t, opt)
    assert fresh.cached("rk4_integrate", lambda: "x") is None
    np.testing.assert_allclose(without.x, with_c.x, rtol=0, atol=1e-12 * np.abs(with_c.x).max())
