"""Nothing silently wrong: each case here was once accepted, or crashed, or lost data.

Zero-frequency modes found as a subspace (a light node between a soft and a stiff spring keeps the
lowest mode: against the closed form of the series springs), absurd values refused up front with
their key path, an alias bomb refused before expansion, clean errors instead of tracebacks, runs
that leave their model's range warned about or failed, failed integrations keeping the trajectory
up to the failure, outputs written with the umask's mode, stale build temporaries removed, and an
unusable ``--out`` found before any work.
"""

import json
import math
import os
import stat
import time
from pathlib import Path

import numpy as np
import pytest

from symflex import cli
from symflex.bodies.lumped import lumped_body
from symflex.scene import load_scene, parse_scene
from symflex.validate import SceneError

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


def _chain(k2, modes=None):
    return lumped_body("c", masses=[1.0, 1e-9, 1.0], positions=[[0, 0], [1, 0], [2, 0]],
                       springs=[(0, 1, 100.0), (1, 2, k2)], n_modes=modes)


@pytest.mark.parametrize("k2", [1e10, 100.0])
def test_a_light_node_keeps_the_lowest_elastic_mode(k2):
    # closed form: the end masses on the series springs k_eff = k1 k2 / (k1 + k2), the light node a
    # massless link (its own mode is sqrt(k/1e-9), far above): omega^2 = k_eff (1/m1 + 1/m3)
    k_eff = 100.0 * k2 / (100.0 + k2)
    f_low = math.sqrt(k_eff * 2.0) / (2 * math.pi)
    b = _chain(k2, modes=1)
    assert b.frequencies_hz[0] == pytest.approx(f_low, rel=1e-6)
    assert len(_chain(k2).frequencies_hz) == 2               # the light node's own axial mode is there too
    # the lowest mode stretches the chain: the end nodes move against each other
    m = b.modes[0]
    assert m[0, 0] * m[2, 0] < 0 and abs(m[0, 0]) == pytest.approx(abs(m[2, 0]), rel=1e-6)


# -- absurd values are refused with their key path --------------------------------------------------------

TWO_MASS = (EX / "two_mass.yaml").read_text()
SPIN = (EX / "spin_up_beam.yaml").read_text()
SPACECRAFT = (EX / "spacecraft_appendages.yaml").read_text()
FOUR_BAR = (EX / "flexible_four_bar.yaml").read_text()
ARM = (EX / "two_link_arm.yaml").read_text()


def _without(text, key):
    return "\n".join(line for line in text.splitlines() if not line.strip().startswith(f"{key}:")) + "\n"


BAD = [
    ("atol 1e308", _without(TWO_MASS, "atol") + "  atol: 1.0e+308\n", "simulation.atol"),
    ("atol 2^63", _without(TWO_MASS, "atol") + f"  atol: {2 ** 63}\n", "simulation.atol"),
    ("atol 2", _without(TWO_MASS, "atol") + "  atol: 2.0\n", "simulation.atol"),
    ("rtol 1e-30", _without(TWO_MASS, "rtol") + "  rtol: 1.0e-30\n", "simulation.rtol"),
    ("rtol 0.5", _without(TWO_MASS, "rtol") + "  rtol: 0.5\n", "simulation.rtol"),
    ("t_end 1e-320", TWO_MASS.replace("t_end: 10.0", "t_end: 1.0e-320"), "simulation.t_end"),
    ("max_num_steps 5", TWO_MASS + "  max_num_steps: 5\n", "simulation.max_num_steps"),
    ("elongation a-a", TWO_MASS.replace("points: [a, b]", "points: [a, a]"), "outputs.stretch.points[1]"),
    ("inertia [1,1,100]", SPACECRAFT.replace("inertia: [400.0, 300.0, 350.0]", "inertia: [1.0, 1.0, 100.0]"),
     "bodies[0].rigid.inertia"),
    ("planar point z", FOUR_BAR.replace("points: {tip: [0.15, 0, 0]}", "points: {tip: [0.15, 0, 0.5]}"),
     "bodies[0].rigid.points.tip[2]"),
    ("planar out-of-plane inertia", ARM.replace("rigid: {mass: 1.0, inertia: [0, 0, 0.1]}",
                                                "rigid: {mass: 1.0, inertia: [1.0e+12, 1.0e+12, 0.1]}", 1),
     "bodies[0].rigid.inertia"),
    ("beam A 2^63", SPIN.replace("A: 7.2968e-5", f"A: {2 ** 63}"), "bodies[0].beam.A"),
    ("beam E 1e308", SPIN.replace("E: 6.8952e+10", "E: 1.0e+308"), "bodies[0].beam.E"),
    ("beam length 1e308", SPIN.replace("length: 8.0", "length: 1.0e+308"), "bodies[0].beam.length"),
    ("Ts -0.0 divisor", SPIN.replace("Ts: 15.0", "Ts: -0.0"), "motion.angle"),
    ("1/0 in a load", TWO_MASS + "loads:\n  - {type: force, value: ['1/0', 0, 0]}\n", "loads[0].value[0]"),
]


@pytest.mark.parametrize("what, text, key", BAD, ids=[b[0] for b in BAD])
def test_absurd_values_are_refused_naming_the_key(what, text, key):
    from symflex.pipeline import prepare
    with pytest.raises(SceneError) as e:
        prepare(parse_scene(text, EX, "bad"))
    assert str(e.value).startswith(key + ":") or str(e.value).startswith(key + " "), str(e.value)


def test_alias_bomb_is_refused_before_expansion():
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    text = "\n".join(lines) + "\nname: *a8\n"
    assert len(text) < 1000
    tic = time.perf_counter()
    with pytest.raises(SceneError, match=r"^<scene>: the YAML expands to .* nodes"):
        parse_scene(text)
    assert time.perf_counter() - tic < 1.0


def test_clean_errors_instead_of_tracebacks(tmp_path, capsys):
    with pytest.raises(SceneError, match=r"^<scene>: not valid YAML at line 3, column 10: the character U\+0000"):
        parse_scene(TWO_MASS.replace("name: two_mass", "name: two\0mass"))
    long = tmp_path / ("x" * 5000 + ".yaml")
    with pytest.raises(SceneError, match=r"^<scene>: cannot read scene file .*\(5\d\d\d characters\)"):
        load_scene(long)
    assert cli.main(["run", str(long), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and len(err) < 300
    assert not (tmp_path / "o").exists()


def test_an_unusable_out_is_found_before_deriving(tmp_path, capsys, monkeypatch):
    import symflex.pipeline as pl
    monkeypatch.setattr(pl, "prepare", lambda *a, **k: pytest.fail("derived before checking --out"))
    (tmp_path / "file").write_text("x")
    for out in (tmp_path / "file", tmp_path / "file" / "sub"):
        assert cli.main(["run", str(EX / "two_mass.yaml"), "--out", str(out), "-q"]) == 1
        err = capsys.readouterr().err
        assert err.startswith(f"symflex: --out {out}: cannot write the results there") and err.count("\n") == 1


# -- files: mode, stale temporaries ----------------------------------------------------------------------


def test_written_files_follow_the_umask(tmp_path):
    from symflex.codegen import atomic_output, write_atomic
    old = os.umask(0o022)
    try:
        write_atomic(tmp_path / "a.txt", "x")
        with atomic_output(tmp_path / "b.png", suffix=".png") as tmp:
            Path(tmp).write_bytes(b"png")
        os.umask(0o027)
        write_atomic(tmp_path / "c.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "b.png").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "c.txt").stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.png", "c.txt"]


def _dead_pid():
    pid = 4_000_000
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return pid
        except PermissionError:
            pass
        pid -= 1


def test_stale_build_temporaries_are_removed_at_the_next_look(tmp_path):
    from symflex.cache import STALE_AGE_S, reusable_manifest
    dead, me = _dead_pid(), os.getpid()
    stale = [f".libm.so.{dead}.abcd1234.so", f".manifest.json.{dead}.zz_00000.tmp", f".gen.{dead}.qwertyui"]
    live = [f".libm.so.{me}.abcd1234.so", ".libm.qwertyui.so", "libm.so", "notes.txt"]
    for name in stale[:2] + live:
        (tmp_path / name).write_bytes(b"")
    (tmp_path / stale[2]).mkdir()
    old = tmp_path / ".libm.oldoldol.so"          # the pre-pid name of a killed compile, hours old
    old.write_bytes(b"")
    os.utime(old, (time.time() - 2 * STALE_AGE_S,) * 2)
    assert reusable_manifest(tmp_path, "0" * 64) is None     # no manifest: rebuild; the look cleans
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(live)


# -- runs that leave their range, runs that fail -----------------------------------------------------------


def _run(tmp_path, text, name):
    scene = tmp_path / f"{name}.yaml"
    scene.write_text(text.replace("name: spin_up_beam", f"name: {name}"))
    return cli.main(["run", str(scene), "--out", str(tmp_path / "out"), "-q", "--no-plot"])


def test_a_deflection_longer_than_the_body_fails_and_keeps_the_trajectory(tmp_path, capsys):
    # the 2000 m spin-up beam: the second-order model "succeeded" with a tip deflection of -9999 m
    assert _run(tmp_path, SPIN.replace("length: 8.0", "length: 2000.0"), "long_beam") == 3
    err = capsys.readouterr().err
    assert "more than its own length 2000 m" in err and "physically impossible" in err
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == [".symflex.lock", "results.partial.csv", "summary.json"]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and "physically impossible" in s["failure"]["reason"]
    rows = np.loadtxt(out / "results.partial.csv", delimiter=",", skiprows=1)
    assert rows[-1, 0] == pytest.approx(s["failure"]["time_reached_s"])
    assert 0 < s["failure"]["time_reached_s"] < 20.0
    assert np.all(np.abs(rows[:, 1]) <= 2000.0)              # what is kept is still possible


def test_a_deflection_beyond_the_model_range_is_a_warning(tmp_path):
    # twice the bundled speed: 0.93 m on 8 m (11.6 %), beyond the 10 % of the second-order model
    assert _run(tmp_path, SPIN.replace("Os: 4.0", "Os: 8.0"), "fast_spin") == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "ok" and len(s["warnings"]) == 1
    assert "beyond the 10% a model of stiffening order 2" in s["warnings"][0]
    assert _run(tmp_path, SPIN, "spin_up_beam") == 0             # the bundled scene stays in range
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["warnings"] == []


def test_an_integrator_failure_keeps_the_trajectory_up_to_it(tmp_path, capsys):
    text = SPIN.replace("integrator: idas", "integrator: rk\n  rk_steps: 1").replace("E: 6.8952e+10", "E: 6.0e+13")
    assert _run(tmp_path, text, "stiff_rk") == 3
    err = capsys.readouterr().err
    assert "rk failed" in err and "Raise simulation.rk_steps to at least" in err and "Traceback" not in err
    out = tmp_path / "out"
    assert not (out / "results.csv").exists()
    s = json.loads((out / "summary.json").read_text())
    rows = np.loadtxt(out / "results.partial.csv", delimiter=",", skiprows=1, ndmin=2)
    assert s["status"] == "failed" and len(rows) == s["failure"]["partial_rows"] >= 1
    assert np.all(np.isfinite(rows))
