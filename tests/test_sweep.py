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
