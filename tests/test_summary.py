"""Summaries, counts and progress lines describe every body of a scene, and the system total."""

import json
from dataclasses import replace

from symflex.run import run_scene
from symflex.scene import load_scene


def test_jointed_scene_summary_lists_every_body(examples_dir, tmp_path):
    sc = load_scene(examples_dir / "flexible_slider_crank.yaml")
    sc = replace(sc, simulation=replace(sc.simulation, t_end=0.005, n_output=6))
    said = []
    r = run_scene(sc, tmp_path, progress=said.append, plot=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert set(s["bodies"]) == {"crank", "rod", "slider"}
    rod, crank = s["bodies"]["rod"], s["bodies"]["crank"]
    assert (rod["source"], rod["frame"], rod["n_modes"], rod["joint"], rod["parent"]) == \
        ("beam", "attached", 3, "revolute", "crank")
    assert (crank["source"], crank["n_modes"], crank["parent"]) == ("rigid", 0, "ground")
    assert len(rod["frequencies_hz"]) == 3 and rod["frequencies_hz"][0] > 0
    assert s["n_bodies"] == 3 and s["n_modes"] == 3
    # the equation counts per body add up to the system total
    assert rod["counts"]["total_ops"] > 0
    assert sum(b["counts"]["total_ops"] for b in s["bodies"].values()) == s["counts"]["total_ops"]
    assert set(s["effects"]["bodies"]) == {"crank", "rod", "slider"}
    for name in ("crank", "rod", "slider"):
        assert any(line.startswith(f"body {name}:") for line in said), said
    assert r.summary["bodies"] == s["bodies"]


def test_one_body_summary_has_its_body(examples_dir, tmp_path):
    sc = load_scene(examples_dir / "two_mass.yaml")
    sc = replace(sc, simulation=replace(sc.simulation, t_end=0.1, n_output=11))
    run_scene(sc, tmp_path, plot=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    b = s["bodies"]["dumbbell"]
    assert (b["source"], b["frame"], b["n_modes"], b["joint"]) == ("lumped", "buckens", 1, "free")
    assert s["effects"]["mode"] == "all" and s["counts"]["total_ops"] == b["counts"]["total_ops"]
