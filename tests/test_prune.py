"""``symflex prune``: terms below the tolerance along the motion are dropped, the model is rebuilt, and the
report's error against the full model is measured (on the scene and on a perturbed scene), not assumed."""

import json
from pathlib import Path

import numpy as np
import pytest

from symflex.cli import main
from symflex.pipeline import derive, prepare
from symflex.prune import equation_terms, pruned_prepared, prune_scene
from symflex.scene import load_scene, parse_scene

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


@pytest.fixture(scope="module")
def spin_up(tmp_path_factory):
    out = tmp_path_factory.mktemp("prune")
    return prune_scene(load_scene(EX / "spin_up_beam.yaml"), 1e-3, out), out


def test_pruning_the_spin_up_beam_stays_within_the_tolerance(spin_up):
    r, _ = spin_up
    assert r["terms"]["dropped"] > 0
    assert r["operations"]["pruned"] < r["operations"]["full"]
    assert r["error"]["tuned"]["within_tolerance"] and r["error"]["tuned"]["max"] <= 1e-3
    # the perturbed scene starts from other initial conditions (a modal displacement)
    assert r["error"]["perturbed"]["initial_modes"][0] != 0
    assert r["error"]["perturbed"]["within_tolerance"] and r["error"]["perturbed"]["max"] <= 1e-3
    assert all(d["relative_contribution"] < 1e-3 for d in r["dropped"])
    assert r["time_per_evaluation_s"]["full"] > 0 and r["time_per_evaluation_s"]["pruned"] > 0


def test_the_pruned_equations_lack_the_dropped_terms_and_are_shown_in_latex(spin_up):
    r, out = spin_up
    prep = prepare(load_scene(EX / "spin_up_beam.yaml"))
    eqs = derive(prep)[prep.structure]
    keys = {t.key for t in equation_terms(eqs)}
    dropped = {f"{d['entry']}:{d['term']}" for d in r["dropped"]}
    assert dropped <= keys
    p2 = pruned_prepared(prep, dropped)
    assert p2.digest != prep.digest                      # the pruned terms enter the hash
    left = {t.key for t in equation_terms(derive(p2)[p2.structure])}
    assert not (dropped & left)
    tex = (out / "equations_pruned.tex").read_text()
    assert "(pruned, tol 0.001)" in tex and r"\mathbb{M}" in tex
    assert json.loads((out / "prune.json").read_text())["terms"] == r["terms"]


def test_the_report_says_when_pruning_is_not_within_the_tolerance():
    """A free tumbling beam: dropping even small terms breaks the conservation of angular momentum; the
    error is measured, so the report's verdict must match it either way."""
    from test_effects import SCENES
    r = prune_scene(parse_scene(SCENES["tumble"], EX), 1e-3)
    for k in ("tuned", "perturbed"):
        e = r["error"][k]
        assert e["within_tolerance"] == (e["max"] <= 1e-3)
        assert np.isfinite(e["max"]) or not e["within_tolerance"]


def test_prune_cli(tmp_path, capsys):
    assert main(["prune", str(EX / "spin_up_beam.yaml"), "--tol", "1e-3", "--out", str(tmp_path), "-q"]) == 0
    text = capsys.readouterr().out
    assert "operations (sympy count)" in text and "time per evaluation" in text and "perturbed scene" in text
    assert (tmp_path / "prune.json").is_file()


def test_prune_rejects_a_bad_tolerance():
    with pytest.raises(ValueError, match="--tol: must be in"):
        prune_scene(load_scene(EX / "two_mass.yaml"), 2.0)
