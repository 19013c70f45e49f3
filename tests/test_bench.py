"""`symflex bench`: work-precision converges, the reference is good enough, the files parse,
and the recommendation keeps its promise (quick settings on the two-mass example)."""

import csv
import sys
from pathlib import Path

import pytest

from symflex.bench import MODEL_COLUMNS, WP_COLUMNS, bench_scene, relative_error
from symflex.cli import build_parser, cmd_bench, main
from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import load_scene
from symflex.simulate import Options

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from sundials_probe import sundials_missing  # noqa: E402
SCENE = ROOT / "examples" / "two_mass.yaml"


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    msgs = []
    r = bench_scene(load_scene(SCENE), out, quick=True, target_error=1e-4, progress=msgs.append)
    return r, out, msgs


def _errors(r, method):
    rows = sorted((x for x in r["work_precision"] if x["method"] == method), key=lambda x: -x["rtol_or_steps"])
    return [x["rtol_or_steps"] for x in rows], [x["error"] for x in rows]


@pytest.mark.parametrize("method", ["idas", "cvodes", pytest.param("idas_c", marks=pytest.mark.skipif(
    sundials_missing() is not None, reason=str(sundials_missing())))])
def test_error_decreases_as_the_tolerance_tightens(bench, method):
    r, _, _ = bench
    rtols, errs = _errors(r, method)
    assert rtols[0] == 1e-3 and 1e-8 in rtols, rtols
    for a, b in zip(errs, errs[1:]):
        assert b < 3 * a, (method, list(zip(rtols, errs)))      # monotone, up to a factor 3 of noise
    assert errs[0] / errs[rtols.index(1e-8)] > 100, list(zip(rtols, errs))


def test_reference_error_estimate_is_below_every_reported_error(bench):
    r, _, _ = bench
    ref = r["reference"]
    assert ref["rtol"] == 1e-12 and set(ref["checks"]) >= {"idas rtol 1e-13"}
    assert 0 <= ref["error_estimate"] < min(x["error"] for x in r["work_precision"])
    assert ref["error_estimate"] < 1e-8


def test_report_files_exist_and_parse(bench):
    r, out, msgs = bench
    with (out / "work_precision.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == WP_COLUMNS
    assert len(rows) - 1 == len(r["work_precision"]) >= 10
    methods = {row[0] for row in rows[1:]}
    assert {"idas", "cvodes", "adams"} <= methods
    for row in rows[1:]:
        assert float(row[1]) > 0 and int(row[2]) > 0 and float(row[3]) > 0 and 0 <= float(row[4]) <= 1
    with (out / "models.csv").open() as fh:
        mrows = list(csv.reader(fh))
    assert mrows[0] == MODEL_COLUMNS
    frames = {row[1] for row in mrows[1:]}
    assert {"buckens", "attached", "centroidal", "tisserand", "free_modes"} == frames
    for row in mrows[1:]:
        d = dict(zip(MODEL_COLUMNS, row))
        assert int(d["total_ops"]) > 0 and int(d["c_bytes"]) > 0 and 0 < float(d["eval_force_s"]) < 1e-3
        assert d["compile_s"] == "cached" or float(d["compile_s"]) > 0
    for png in ("work_precision.png", "models.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (out / "report.md").read_text()
    assert "**Recommendation:" in text and "Re-run: error" in text
    assert f"{r['reference']['error_estimate']:.3g}" in text
    # frames with the same physics agree: each starts from the scene's state mapped through the nodes
    # (symflex.frame_map), free_modes too although it rescales the modes
    by = {m["frame"]: m for m in r["models"]}
    assert by["attached"]["error"] < 1e-5 and by["tisserand"]["error"] < 1e-5
    assert by["free_modes"]["error"] < 1e-5 and by["free_modes"]["note"] == ""
    assert any("work-precision: idas rtol" in m for m in msgs)


def test_recommendation_meets_its_target_when_rerun(bench):
    r, _, _ = bench
    rec = r["recommendation"]
    assert rec["met"] and rec["error"] <= rec["target_error"] == 1e-4
    # cheapest: nothing that meets the target is faster
    assert all(x["time_s"] >= rec["time_s"] for x in r["work_precision"] if x["error"] <= 1e-4)
    prep = prepare(load_scene(SCENE))
    b = build(prep)
    i = prep.scene.outputs.index(next(o for o in prep.scene.outputs if o.name == r["output"]))
    ref = simulate_scene(prep, b, Options(r["reference"]["method"], 1e-12, r["reference"]["atol"],
                                          max_num_steps=10 ** 6)).y[:, i]
    assert relative_error(ref, r["reference"]["y"]) < 1e-8
    res = simulate_scene(prep, b, rec["options"])
    err = relative_error(res.y[:, i], ref)
    assert err <= rec["target_error"]
    assert err == pytest.approx(rec["rerun_error"], rel=0.1, abs=1e-9)


def test_cli_wiring_and_bad_output(tmp_path, capsys):
    args = build_parser().parse_args(["bench", str(SCENE), "--out", str(tmp_path), "--quick",
                                      "--target-error", "1e-3", "--output", "omega_z"])
    assert args.func is cmd_bench and args.quick and args.target_error == 1e-3 and args.output == "omega_z"
    assert main(["bench", str(SCENE), "--out", str(tmp_path), "--output", "nope", "-q"]) == 2   # bad command line
    assert "stretch, omega_z" in capsys.readouterr().err


def test_model_axis_offers_the_other_stiffening_order():
    from symflex.bench import QUICK, _variants
    for example, other in (("spin_up_beam", 4), ("spin_up_beam_fourth_order", 2)):
        sc = load_scene(ROOT / "examples" / f"{example}.yaml")
        vs = {label: v for label, _, _, v in _variants(sc, QUICK)}
        v = vs[f"stiffening order {other}"]
        assert v.bodies[0].source.get("stiffening_order", 2) == other
        assert {k: x for k, x in v.bodies[0].source.items() if k != "stiffening_order"} == \
            {k: x for k, x in sc.bodies[0].source.items() if k != "stiffening_order"}
    vs = [label for label, *_ in _variants(load_scene(SCENE), QUICK)]
    assert not any(label.startswith("stiffening") for label in vs)
