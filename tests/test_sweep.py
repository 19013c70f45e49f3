"""`symflex sweep`: every point of the grid is the run of the scene with those parameter values,
computed on one build, in parallel (a process pool, or Dask when installed)."""

import csv
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from symflex.cli import main
from symflex.run import run_scene
from symflex.scene import parse_scene
from symflex.sweep import parse_settings, sweep_scene, write_sweep
from symflex.validate import SceneError

ROOT = Path(__file__).resolve().parent.parent
TEXT = (ROOT / "examples" / "spin_up_beam.yaml").read_text().replace("t_end: 20.0", "t_end: 5.0").replace(
    "n_output: 401", "n_output: 101").replace("name: spin_up_beam", "name: spin_up_sweep")
SCHEDULERS = ["processes", "serial"] + (["dask"] if importlib.util.find_spec("dask") else [])


@pytest.fixture(scope="module")
def direct(tmp_path_factory):
    """Each point run on its own, the scene text edited (the independent path)."""
    cache = tmp_path_factory.mktemp("direct-cache")
    out = {}
    for Os in (3.0, 4.5):
        for Ts in (10.0, 15.0):
            text = TEXT.replace("Ts: 15.0, Os: 4.0", f"Ts: {Ts}, Os: {Os}")
            out[(Os, Ts)] = run_scene(parse_scene(text, ROOT / "examples"), out=None, cache=cache).result
    return out


@pytest.mark.parametrize("scheduler", SCHEDULERS)
def test_sweep_points_are_the_direct_runs(scheduler, direct, tmp_path):
    sc = parse_scene(TEXT, ROOT / "examples")
    cache = tmp_path / "cache"
    r = sweep_scene(sc, parse_settings(sc, ["Os=3,4.5", "Ts=10,15"]), workers=2, scheduler=scheduler, cache=cache)
    assert r.scheduler == scheduler
    assert len([d for d in cache.iterdir() if d.is_dir()]) == 1          # one build for the whole grid
    assert [tuple(pt.values()) for pt in r.points] == [(3.0, 10.0), (3.0, 15.0), (4.5, 10.0), (4.5, 15.0)]
    for k, pt in enumerate(r.points):
        ref = direct[(pt["Os"], pt["Ts"])]
        np.testing.assert_allclose(r.t, ref.t)
        np.testing.assert_allclose(r.y[k], ref.y, rtol=0, atol=1e-12 * np.abs(ref.y).max())
    # the parameters matter: the faster spin bends the beam further
    tip = r.outputs.index("tip_deflection")
    assert np.abs(r.y[2, :, tip]).max() > 1.2 * np.abs(r.y[0, :, tip]).max()


def test_sweep_cli_writes_csv_npz_and_plot(tmp_path, capsys):
    path = tmp_path / "spin_up_sweep.yaml"
    path.write_text(TEXT)
    assert main(["sweep", str(path), "--set", "Os=3,4", "--out", str(tmp_path / "sw"), "--workers", "1",
                 "--cache", str(tmp_path / "cache"), "-q"]) == 0
    rows = list(csv.DictReader((tmp_path / "sw" / "sweep.csv").open()))
    assert [float(r["Os"]) for r in rows] == [3.0, 4.0]
    assert {"tip_deflection_final", "tip_deflection_min", "hub_torque_max", "integration_s"} <= set(rows[0])
    data = np.load(tmp_path / "sw" / "sweep.npz")
    assert data["y"].shape == (2, 101, 2)
    assert float(rows[1]["tip_deflection_min"]) == pytest.approx(data["y"][1, :, 0].min(), rel=1e-15)
    assert (tmp_path / "sw" / "sweep.png").stat().st_size > 1000
    shown = capsys.readouterr().out.splitlines()     # a short table, not the CSV
    assert shown[0].split() == ["Os", "tip_deflection(end)", "hub_torque(end)", "integration", "[s]"]
    assert float(shown[2].split()[1]) == pytest.approx(float(rows[1]["tip_deflection_final"]), rel=1e-5)


@pytest.mark.parametrize("setting, match", [
    (["Omega=1,2"], "not a parameter of scene spin_up_sweep.*Os, Ts"),
    (["Os=1,x"], "Os: values must be finite numbers, got 'x'"),
    (["Os"], "expected NAME=v1,v2"),
    (["Os=1", "Os=2"], "Os: given twice"),
    ([], "at least one parameter"),
])
def test_bad_settings_name_the_problem(setting, match):
    sc = parse_scene(TEXT, ROOT / "examples")
    with pytest.raises(SceneError, match=match):
        parse_settings(sc, setting)


def test_write_sweep_is_atomic_and_complete(tmp_path):
    sc = parse_scene(TEXT, ROOT / "examples")
    r = sweep_scene(sc, {"Os": [4.0]}, workers=1, cache=tmp_path / "cache")
    files = write_sweep(r, tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["sweep.csv", "sweep.npz", "sweep.png"]
    assert all(f.exists() for f in files.values())


# --- sweeps over the body itself: new invariants per point, one build ---------------------------------

def test_body_value_sweep_equals_runs_of_the_edited_scene(tmp_path):
    """A sweep of the beam's E on one build: each point is the run of the scene file with that E written in
    (the scene text edited, prepared and built on its own: the independent path)."""
    sc = parse_scene(TEXT, ROOT / "examples")
    cache = tmp_path / "cache"
    grid = parse_settings(sc, ["bodies[0].beam.E=5.0e10:9.0e10:2"])
    assert grid == {"bodies[0].beam.E": [5.0e10, 9.0e10]}
    r = sweep_scene(sc, grid, workers=1, scheduler="serial", cache=cache)
    assert len([d for d in cache.iterdir() if d.is_dir()]) == 1          # one build for the whole sweep
    tip = r.outputs.index("tip_deflection")
    for k, E in enumerate((5.0e10, 9.0e10)):
        text = TEXT.replace("E: 6.8952e+10", f"E: {E!r}")
        assert text != TEXT
        ref = run_scene(parse_scene(text, ROOT / "examples"), out=None, cache=tmp_path / "direct").result
        np.testing.assert_allclose(r.y[k], ref.y, rtol=0, atol=1e-12 * np.abs(ref.y).max())
    # E matters: the stiffer beam deflects less under the same spin-up (static-like deflection ~ 1/E)
    assert np.abs(r.y[1, :, tip]).max() < 0.8 * np.abs(r.y[0, :, tip]).max()


def test_ranges_and_short_body_names():
    sc = parse_scene(TEXT, ROOT / "examples")
    g = parse_settings(sc, ["Os=3:4:3", "beam.rho=2000,2500:3000:2"])
    assert g == {"Os": [3.0, 3.5, 4.0], "beam.rho": [2000.0, 2500.0, 3000.0]}


@pytest.mark.parametrize("setting, match", [
    (["beam.frame=1"], "frame of body beam is not a value of its beam source block"),
    (["bodies[0].lumped.E=1"], "is a beam body, not lumped"),
    (["bodies[2].beam.E=1"], "has 1 bodies"),
    (["hub.E=1"], "no body named 'hub'"),
    (["beam.Foo=1"], r"bodies\[0\]\.beam\.Foo: unknown key"),
    (["beam.E=-1"], r"bodies\[0\]\.beam\.E: must be > 0, got -1"),
    (["beam.E=1e10:2e10:1"], "count of start:stop:count must be an integer >= 2, got '1'"),
    (["beam.E=1e10:2e10"], "expected a number or start:stop:count"),
    (["beam.E=7e10", "bodies[0].beam.E=8e10"], r"given twice \(as beam.E\)"),
])
def test_bad_body_settings_name_the_problem(setting, match):
    sc = parse_scene(TEXT, ROOT / "examples")
    with pytest.raises(SceneError, match=match):
        parse_settings(sc, setting)


def test_a_structural_change_is_refused_before_any_build(tmp_path):
    sc = parse_scene(TEXT, ROOT / "examples")
    with pytest.raises(SceneError, match=r"beam.modes=3: changes the structure of body beam \(n_modes: 4 -> 3"):
        sweep_scene(sc, parse_settings(sc, ["beam.modes=4,3"]), workers=1, cache=tmp_path / "cache")
    assert not (tmp_path / "cache").exists()


def test_a_bare_key_names_the_one_body_value():
    """``--set E=60e9:80e9:5`` in a one-body scene: the beam's E, five values; the same value named twice
    (bare and by key path) is refused."""
    from symflex.scene import SceneError, load_scene
    from symflex.sweep import edited_scene, parse_settings
    s = load_scene(Path(__file__).resolve().parent.parent / "examples" / "spin_up_beam.yaml")
    grid = parse_settings(s, ["E=60e9:80e9:5"])
    assert grid == {"E": [6e10, 6.5e10, 7e10, 7.5e10, 8e10]}
    assert edited_scene(s, {"E": 6.5e10}).bodies[0] != s.bodies[0]
    with pytest.raises(SceneError, match="given twice"):
        parse_settings(s, ["E=6e10", "bodies[0].beam.E=7e10"])
