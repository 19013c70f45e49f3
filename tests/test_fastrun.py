"""Warm ``symflex run`` from its run record (symflex.fastrun): the same files as the normal path, bit for
bit, without importing numpy, CasADi, sympy or YAML; the normal path whenever the record cannot serve."""

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from symflex import fastrun
from symflex.cli import main
from symflex.fastrun_record import range_bounds, write_record

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from sundials_probe import sundials_missing  # noqa: E402
HEAVY = ("numpy", "casadi", "sympy", "yaml", "scipy", "jinja2", "matplotlib")

# a warm run in a fresh interpreter: its exit code and the heavy packages it imported
CHILD = r"""
import json, sys
from symflex.cli import main
rc = main(sys.argv[1:])
heavy = sorted({m.split(".")[0] for m in sys.modules} & set(%r))
print("MODULES " + json.dumps({"heavy": heavy, "run": "symflex.run" in sys.modules}))
sys.exit(rc)
""" % (HEAVY,)


def _scene(tmp_path, example, edits=(), name=None):
    text = (ROOT / "examples" / f"{example}.yaml").read_text()
    for a, b in edits:
        assert a in text, a
        text = text.replace(a, b)
    path = tmp_path / f"{name or example}.yaml"
    path.write_text(text)
    return path


def _cache():
    return Path(os.environ["SYMFLEX_CACHE"])


def _run(scene, out, *extra):
    return main(["run", str(scene), "--out", str(out), "--cache", str(_cache()), "--no-plot", "-q", *extra])


def _child(scene, out, env=None):
    r = subprocess.run([sys.executable, "-c", CHILD, "run", str(scene), "--out", str(out), "--cache", str(_cache()),
                        "--no-plot", "-q"], capture_output=True, text=True, env=dict(os.environ, **(env or {})),
                       cwd=os.getcwd(), timeout=300)
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("MODULES "))
    return json.loads(line[len("MODULES "):]), r.stdout


def _same_files(a: Path, b: Path, warm: bool = True):
    """The same results.csv and summary.json (but for times); ``warm``: both runs reused their build (the
    same timings keys; a cold run has the build's too)."""
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert sorted(sa) == sorted(sb)
    for k in sa:
        if k == "timings_s":
            assert sorted(sa[k]) == sorted(sb[k]) or not warm
        elif k == "build" and not warm:
            assert {**sa[k], "reused": 0} == {**sb[k], "reused": 0}
        elif k == "integrator":
            assert {**sa[k], "wall_time_s": 0} == {**sb[k], "wall_time_s": 0}
        else:
            assert sa[k] == sb[k], k


SPIN_SHORT = (("t_end: 20.0", "t_end: 2.0"), ("n_output: 401", "n_output: 41"))
CASES = {
    "spin_up_beam idas": ("spin_up_beam", SPIN_SHORT),
    "spin_up_beam rk": ("spin_up_beam", SPIN_SHORT + (("integrator: idas", "integrator: rk\n  rk_steps: 20"),)),
    "two_mass idas": ("two_mass", (("t_end: 10.0", "t_end: 1.0"), ("n_output: 1001", "n_output: 101"))),
    "two_mass cvodes": ("two_mass", (("t_end: 10.0", "t_end: 1.0"), ("n_output: 1001", "n_output: 101"),
                                     ("integrator: idas", "integrator: cvodes"))),
    "two_mass idas_c": ("two_mass", (("t_end: 10.0", "t_end: 1.0"), ("n_output: 1001", "n_output: 101"),
                                     ("integrator: idas", "integrator: idas_c"))),
}




@pytest.mark.parametrize("case", sorted(CASES))
def test_a_warm_run_gives_the_normal_paths_files_without_numpy_or_casadi(case, tmp_path):
    if case.endswith("idas_c") and sundials_missing():
        pytest.skip(sundials_missing())
    example, edits = CASES[case]
    scene = _scene(tmp_path, example, edits)
    assert _run(scene, tmp_path / "normal") == 0                  # no record yet: the normal path, which writes one
    assert fastrun.record_path(_cache(), scene, fastrun.run_key(scene)).is_file()
    mods, out = _child(scene, tmp_path / "warm")
    assert mods == {"heavy": [], "run": False}, mods              # served by the record
    assert "results:" in out and "summary:" in out
    _same_files(tmp_path / "normal", tmp_path / "warm", warm=False)
    mods, _ = _child(scene, tmp_path / "off", {"SYMFLEX_FAST_RUN": "0"})
    assert "casadi" in mods["heavy"] and mods["run"]               # switched off: the normal path
    _same_files(tmp_path / "off", tmp_path / "warm")


@pytest.mark.slow
def test_the_fourth_order_spin_up_scene_runs_warm_with_the_same_files(tmp_path):
    scene = _scene(tmp_path, "spin_up_beam_fourth_order")
    assert _run(scene, tmp_path / "normal") == 0
    mods, _ = _child(scene, tmp_path / "warm")
    assert mods == {"heavy": [], "run": False}
    _same_files(tmp_path / "normal", tmp_path / "warm", warm=False)


def _recorded(tmp_path, case="spin_up_beam idas"):
    if case.endswith("idas_c") and sundials_missing():
        pytest.skip(sundials_missing())
    example, edits = CASES[case]
    scene = _scene(tmp_path, example, edits)
    assert _run(scene, tmp_path / "normal") == 0
    return scene, fastrun.record_path(_cache(), scene, fastrun.run_key(scene))


def _edit(path: Path, **changes):
    rec = json.loads(path.read_text())
    rec.update(changes)
    path.write_text(json.dumps(rec))


def test_the_normal_path_runs_when_the_record_cannot_serve(tmp_path, caplog, monkeypatch):
    scene, rec = _recorded(tmp_path)
    caplog.set_level("INFO", logger="symflex.fastrun")
    assert fastrun.fast_run(scene, tmp_path / "w", _cache(), plot=False) is not None
    monkeypatch.setenv("SYMFLEX_FAST_RUN", "0")
    assert fastrun.fast_run(scene, tmp_path / "w", _cache(), plot=False) is None
    monkeypatch.delenv("SYMFLEX_FAST_RUN")
    good = rec.read_text()
    for change, why in (({"trajectory_sha256": "0" * 64}, "trajectory differs"),
                        ({"library_sha256": "0" * 64}, "not the one recorded"),
                        ({"ranges": [dict(json.loads(good)["ranges"][0], limit=1e-6)]}, "range check may warn"),
                        ({"key": "another"}, "another key"),
                        ({"options": {}}, "unusable (KeyError")):
        _edit(rec, **change)
        caplog.clear()
        assert fastrun.fast_run(scene, tmp_path / "w", _cache(), plot=False) is None, why
        assert why in caplog.text
        rec.write_text(good)
    # an edited scene file has another key: no record, the normal path (which records it again)
    scene.write_text(scene.read_text().replace("n_output: 41", "n_output: 21"))
    caplog.clear()
    assert fastrun.fast_run(scene, tmp_path / "w", _cache(), plot=False) is None
    assert "no run record" in caplog.text
    assert _run(scene, tmp_path / "edited") == 0
    assert len((tmp_path / "edited" / "results.csv").read_text().splitlines()) == 22
    assert fastrun.fast_run(scene, tmp_path / "w2", _cache(), plot=False) is not None
    _same_files(tmp_path / "edited", tmp_path / "w2", warm=False)


def test_a_file_the_scene_names_is_part_of_the_key(tmp_path, caplog):
    scene, rec = _recorded(tmp_path)
    named = tmp_path / "named.txt"
    named.write_text("1")
    _edit(rec, files={str(named): "0" * 64})
    caplog.set_level("INFO", logger="symflex.fastrun")
    assert fastrun.fast_run(scene, tmp_path / "w", _cache(), plot=False) is None
    assert "named.txt changed" in caplog.text


def test_a_scene_with_inputs_keeps_the_normal_path(tmp_path, caplog):
    scene = _scene(tmp_path, "two_mass", (("t_end: 10.0", "t_end: 0.5"), ("n_output: 1001", "n_output: 11"),
                                          ("planar: true", "planar: true\ninputs:\n  f: {unit: N, default: \"0\"}")),
                   name="two_mass_inputs")
    caplog.set_level("INFO", logger="symflex.fastrun_record")
    assert _run(scene, tmp_path / "a") == 0
    assert "a model with inputs" in caplog.text
    assert not fastrun.record_path(_cache(), scene, fastrun.run_key(scene)).exists()
    mods, _ = _child(scene, tmp_path / "b")
    assert "casadi" in mods["heavy"]
    _same_files(tmp_path / "a", tmp_path / "b", warm=False)


def test_the_range_bound_limit_is_where_check_ranges_starts_to_warn(tmp_path):
    """Below the recorded limit check_ranges says nothing; just above the exact deflection's limit it warns."""
    from symflex.ranges import check_ranges, deflections
    from symflex.run import run_scene
    from symflex.scene import load_scene
    sc = load_scene(_scene(tmp_path, "spin_up_beam", SPIN_SHORT))
    r = run_scene(sc, None, cache=_cache(), plot=False)
    (b,) = range_bounds(r.prepared, r.result.layout.x)
    x = r.result.x
    cols = b["columns"]
    bound = (np.abs(x[:, cols]) * np.array(b["max_mode_norm"])).sum(axis=1).max()
    exact = deflections(r.prepared.parts[0], x[:, cols]).max()
    assert exact <= bound * (1 + 1e-12)
    for scale, warns in ((0.999 * b["limit"] / bound, False), (1.001 * b["limit"] / exact, True)):
        xs = x.copy()
        xs[:, cols] *= scale
        w, impossible = check_ranges(r.prepared, replace(r.result, x=xs))
        assert bool(w) is warns and impossible is None, (scale, w)


def test_a_run_record_is_not_written_for_a_run_with_warnings(tmp_path, caplog):
    from symflex.run import run_scene
    from symflex.scene import load_scene
    scene = _scene(tmp_path, "spin_up_beam", SPIN_SHORT)
    r = run_scene(load_scene(scene), None, cache=_cache(), plot=False)
    r = replace(r, summary=dict(r.summary, warnings=["a warning"]))
    caplog.set_level("INFO", logger="symflex.fastrun_record")
    assert write_record(scene, _cache(), r) is None
    assert "the run has warnings" in caplog.text


def test_a_new_record_replaces_the_older_one_of_the_same_scene_file(tmp_path):
    scene, rec = _recorded(tmp_path)
    old = rec.with_name(rec.name.replace(rec.name.rsplit("-", 1)[1], "0" * 32 + ".json"))
    old.write_text(rec.read_text())                   # as a record of an earlier key
    rec.unlink()
    assert _run(scene, tmp_path / "again") == 0       # no record of this key: the normal path writes one
    assert rec.is_file() and not old.exists()


def test_a_run_that_logs_a_warning_leaves_no_record(tmp_path, monkeypatch):
    import logging

    import symflex.run
    scene = _scene(tmp_path, "spin_up_beam", SPIN_SHORT)
    real = symflex.run.run_scene

    def warn_then_run(*a, **k):
        logging.getLogger("symflex.test").warning("something the user should see again")
        return real(*a, **k)
    monkeypatch.setattr(symflex.run, "run_scene", warn_then_run)
    assert _run(scene, tmp_path / "out") == 0
    assert not fastrun.record_path(_cache(), scene, fastrun.run_key(scene)).exists()
