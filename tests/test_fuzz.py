"""A seeded fuzzer over every example scene: bad input gets one clear message, never a traceback.

Each case mutates one example (delete a key, swap a value's type, put in a special number, an
expression, a name or a file, rewire a joint or a loop, or abuse the YAML text) and checks the
invariant: the scene is accepted (and, for the cases that run, exits 0 with finite outputs), or it
is refused with one message whose first part is a key path of the document (``<scene>`` for the
whole file), within 60 s, with no traceback and nothing written anywhere (a simulation failure,
exit 3, writes only ``results.partial.csv`` and ``summary.json``).

Most cases stop after validation (``parse_scene`` and ``prepare``: the bodies, their modes, the
frame bases, the expressions over the run); a few run the whole command in-process on the
session's build cache. The default run is a fast subset (the two examples whose modes take
seconds are only parsed there); ``-m slow`` runs 600 validation cases and
60 runs. ``python tests/test_fuzz.py [--cases N] [--runs N]`` prints the counts.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import random
import re
import signal
import sys
import traceback
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.yaml"))
LIMIT_S = 60

SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 2 ** 63, -(2 ** 63), 0, -1, 1e-320, 1e15, 1e16]
TYPES = ["abc", [1, 2], {"a": 1}, True, None, 3, 2.5, "", [], {}]
EXPRESSIONS = ["1/0", "sqrt(-1)", "log(0)", "t^1000", "exp(1000*t)", "__import__('os').system('true')",
               "x" * 5000, "((((1", "a b", "1e308*1e308", "piecewise(t < 1, 1)", "t/(t-t)", "asin(2)",
               "sin(t)" + "*sin(t)" * 300, "0/0", "2^1024", "lambda: 1", "${HOME}", "1e999", "-0.0"]
NAMES = ["", "a b", "é", "__class__", "t", "1abc", "x" * 5000, "ground", "pi", "sin", "../x", "a.b", "a\0b"]
FILES = ["/etc/passwd", "../../../../etc/passwd", "x" * 5000 + ".npz", "missing.npz", "", ".", "/dev/zero",
         "a\0b.npz", "~/x.npz"]
TEXT_ABUSE = ["nul", "tab", "duplicate", "merge", "bomb", "deep", "bom", "truncate", "python_tag", "binary",
              "huge_int", "anchor_cycle", "control", "long_line", "empty", "list_doc", "multi_doc"]


def _paths(node, path=()):
    """Every (path, value) of a YAML document, containers included."""
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, path + (i,))


def _set(doc, path, value=None, delete=False):
    d = doc
    for k in path[:-1]:
        d = d[k]
    if delete:
        del d[path[-1]]
    else:
        d[path[-1]] = value


def _mutate_text(rng: random.Random, text: str) -> tuple[str, str]:
    kind = rng.choice(TEXT_ABUSE)
    lines = text.splitlines()
    i = rng.randrange(len(lines))
    if kind == "nul":
        pos = rng.randrange(len(text))
        text = text[:pos] + "\0" + text[pos:]
    elif kind == "tab":
        lines[i] = "\t" + lines[i]
        text = "\n".join(lines)
    elif kind == "duplicate":
        top = [ln for ln in lines if re.match(r"^[a-z_]+:", ln)]
        text += "\n" + rng.choice(top) + "\n"
    elif kind == "merge":
        text += "\nbase: &b {x: 1}\nother:\n  <<: *b\n"
    elif kind == "bomb":
        bomb = ["b0: &b0 [x, x, x, x, x, x, x, x, x]"]
        bomb += [f"b{k}: &b{k} [" + ", ".join([f"*b{k - 1}"] * 9) + "]" for k in range(1, 9)]
        text = "\n".join(bomb) + "\n" + text
    elif kind == "deep":
        text += "\ndeep: " + "[" * 5000 + "]" * 5000 + "\n"
    elif kind == "bom":
        text = "\ufeff" + text
    elif kind == "truncate":
        text = text[:rng.randrange(len(text))]
    elif kind == "python_tag":
        text += "\nevil: !!python/object/apply:os.system ['true']\n"
    elif kind == "binary":
        text += "\nblob: !!binary aGVsbG8=\n"
    elif kind == "huge_int":
        text += "\nparameters2: " + "9" * 5000 + "\n"
    elif kind == "anchor_cycle":
        text += "\ncycle: &c [*c]\n"
    elif kind == "control":
        pos = rng.randrange(len(text))
        text = text[:pos] + rng.choice(["\x07", "\x1b", "\x7f", "\ud800"[:0] + "\x85"]) + text[pos:]
    elif kind == "long_line":
        text += "\nname: " + "n" * 200_000 + "\n"
    elif kind == "empty":
        text = rng.choice(["", "---\n", "~\n", "# only a comment\n"])
    elif kind == "list_doc":
        text = "- " + "\n  ".join(lines) + "\n"
    elif kind == "multi_doc":
        text += "\n---\nname: second\n"
    return text, f"yaml:{kind}"


def _mutate_doc(rng: random.Random, doc) -> str:
    paths = [p for p, _ in _paths(doc) if p]
    kind = rng.choice(["delete", "type", "special", "expression", "name", "file", "joint", "loop", "extra"])
    path = rng.choice(paths)
    value = None
    if kind == "delete":
        _set(doc, path, delete=True)
    elif kind == "type":
        _set(doc, path, rng.choice(TYPES))
    elif kind == "special":
        nums = [p for p, v in _paths(doc) if p and isinstance(v, (int, float)) and not isinstance(v, bool)]
        path = rng.choice(nums or paths)
        _set(doc, path, rng.choice(SPECIAL))
    elif kind == "expression":
        exprs = [p for p, v in _paths(doc) if p and (isinstance(v, str) or isinstance(v, (int, float)))]
        path = rng.choice(exprs or paths)
        _set(doc, path, rng.choice(EXPRESSIONS))
    elif kind == "name":
        names = [p for p, v in _paths(doc) if p and isinstance(v, str) and re.fullmatch(r"[A-Za-z_]\w*", v)]
        keyed = [p for p, _ in _paths(doc) if len(p) >= 2 and isinstance(p[-1], str) and p[0] in
                 ("outputs", "parameters", "points")]
        if keyed and rng.random() < 0.3:        # rename a key (an output, a parameter, a point)
            path = rng.choice(keyed)
            parent = doc
            for k in path[:-1]:
                parent = parent[k]
            parent[rng.choice(NAMES)] = parent.pop(path[-1])
        else:
            path = rng.choice(names or paths)
            _set(doc, path, rng.choice(NAMES))
    elif kind == "file":
        bodies = doc.get("bodies") if isinstance(doc, dict) else None
        if isinstance(bodies, list) and bodies:
            i = rng.randrange(len(bodies))
            bodies[i] = {k: v for k, v in bodies[i].items() if k not in ("beam", "lumped", "fe", "rigid")}
            bodies[i]["fe"] = {"file": rng.choice(FILES), "modes": 2}
            path = ("bodies", i, "fe", "file")
        else:
            _set(doc, path, rng.choice(FILES))
    elif kind == "joint":
        joints = [p for p, v in _paths(doc) if p and p[-1] == "joint" and isinstance(v, dict)]
        if joints:
            path = rng.choice(joints) + (rng.choice(["parent", "type", "at", "axis", "drive", "value", "q0"]),)
            value = rng.choice(["ground", "nope", doc["bodies"][path[1]].get("name", "body"), "revolute",
                                "free", "spherical", "prismatic", "fixed", [0, 0, 0], [1, 0, 0], "tip", 1e308,
                                "prescribed", "force", "1/0"])
            _set(doc, path, value)
        else:
            _set(doc, path, rng.choice(TYPES))
    elif kind == "loop":
        loops = [p for p, v in _paths(doc) if len(p) == 2 and p[0] == "loops"]
        if loops:
            path = rng.choice(loops) + (rng.choice(["a", "b"]), rng.choice(["body", "point", "axis"]))
            _set(doc, path, rng.choice(["ground", "nope", "tip", [0, 0, 0], [1, 0, 0], "root", 5, None]))
        elif isinstance(doc, dict) and isinstance(doc.get("bodies"), list):
            doc["loops"] = [{"name": "l", "type": "revolute", "a": {"body": doc["bodies"][0].get("name", "x"),
                                                                    "point": "tip"},
                             "b": {"body": "ground", "point": [0, 0, 0]}}]
            path = ("loops",)
        else:
            _set(doc, path, rng.choice(TYPES))
    elif kind == "extra":
        parent_paths = [p for p, v in _paths(doc) if isinstance(v, dict)]
        pp = rng.choice(parent_paths)
        parent = doc
        for k in pp:
            parent = parent[k]
        parent[rng.choice(["typo", "E2", "masses_", "frame", "spin", "effects", "inputs"])] = rng.choice(
            TYPES + SPECIAL[:3])
        path = pp
    return f"{kind}:{'.'.join(map(str, path))}"


def make_case(seed: int) -> tuple[Path, str, str]:
    """(example, mutated text, description) for ``seed``."""
    rng = random.Random(seed)
    example = EXAMPLES[seed % len(EXAMPLES)]
    text = example.read_text()
    if rng.random() < 0.2:
        text, what = _mutate_text(rng, text)
    else:
        doc = yaml.safe_load(text)
        what = _mutate_doc(rng, doc)
        for _ in range(rng.choice([0, 0, 0, 1, 2])):          # sometimes more than one change
            what += " + " + _mutate_doc(rng, doc)
        text = yaml.safe_dump(doc, allow_unicode=True, sort_keys=False)
    return example, text, f"{example.stem} seed {seed} {what}"


def _top_keys(text: str) -> set:
    try:
        doc = yaml.safe_load(text)
    except Exception:
        return set()
    return set(map(str, doc)) if isinstance(doc, dict) else set()


_KEY = re.compile(r"^([^\s:\[.]+)")


def names_a_key(msg: str, text: str) -> bool:
    """The message starts with a key path of the document (its first part a top-level key), or <scene>."""
    if msg.startswith("<scene>:") or msg.startswith("<scene> "):
        return True
    m = _KEY.match(msg)
    if not m:
        return False
    first = m.group(1)
    return first in _top_keys(text) or first in ("bodies", "outputs", "simulation", "initial", "motion",
                                                 "loops", "loads", "parameters", "analysis", "build",
                                                 "effects", "inputs", "gravity", "name", "planar")


class _Timeout(Exception):
    pass


@contextlib.contextmanager
def _time_limit(seconds: int):
    def handler(signum, frame):
        raise _Timeout(f"over {seconds} s")
    old = signal.signal(signal.SIGALRM, handler)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def check_validation(text: str, directory: Path, build_bodies: bool = True) -> tuple[str, str]:
    """Validate ``text``: ("accepted", "") or ("refused", message); raises AssertionError on a
    traceback, a message naming no key path, or a time-out. ``build_bodies``: also ``prepare`` (the
    bodies, modes, frames and expressions), else the parser alone."""
    from symflex.pipeline import prepare
    from symflex.scene import parse_scene
    from symflex.validate import SceneError
    try:
        with _time_limit(LIMIT_S):
            scene = parse_scene(text, directory, "fuzz")
            if build_bodies:
                prepare(scene)
        return "accepted", ""
    except SceneError as e:
        msg = str(e)
        assert "\n" not in msg.strip() or msg.startswith("<scene>"), f"multi-line message: {msg[:300]}"
        assert "Traceback" not in msg, msg[:300]
        assert names_a_key(msg, text), f"no key path: {msg[:300]}"
        return "refused", msg
    except BaseException as e:          # noqa: BLE001 - a traceback is the failure we look for
        raise AssertionError("".join(traceback.format_exception(e))[-3000:]) from None


def _listing(d: Path) -> dict:
    return {p.relative_to(d): (p.stat().st_size, p.stat().st_mtime_ns) for p in d.rglob("*")}


def check_run(text: str, work: Path) -> tuple[str, str]:
    """``symflex run`` in-process on ``text``: ("ok" | "refused" | "failed", message); raises
    AssertionError when the invariant breaks."""
    from symflex import cli
    scene_dir = work / "scene"
    scene_dir.mkdir(parents=True, exist_ok=True)
    scene = scene_dir / "fuzz.yaml"
    scene.write_text(text)
    out = work / "out"
    before = _listing(scene_dir)
    err, sout = io.StringIO(), io.StringIO()
    try:
        with _time_limit(LIMIT_S), contextlib.redirect_stderr(err), contextlib.redirect_stdout(sout):
            rc = cli.main(["run", str(scene), "--out", str(out), "-q", "--no-plot"])
    except BaseException as e:          # noqa: BLE001
        raise AssertionError("".join(traceback.format_exception(e))[-3000:]) from None
    msg = err.getvalue()
    assert _listing(scene_dir) == before, "files touched next to the scene"
    assert "Traceback" not in msg, msg[-2000:]
    written = sorted(p.name for p in out.iterdir()) if out.exists() else []
    if rc == 0:
        y = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1, ndmin=2)
        assert np.all(np.isfinite(y)), "non-finite outputs in a successful run"
        return "ok", ""
    lines = [ln for ln in msg.splitlines() if ln.startswith("symflex:")]
    assert len(lines) == 1, f"expected one message, got: {msg[-2000:]}"
    if rc == 2:
        assert written == [], f"a refused scene wrote {written}"
        assert names_a_key(lines[0].removeprefix("symflex: invalid scene: "), text), lines[0]
        return "refused", lines[0]
    assert rc == 3, f"exit {rc}: {msg[-1000:]}"
    assert set(written) <= {".symflex.lock", "results.partial.csv", "summary.json"}, written
    return "failed", lines[0]


def _short(e) -> str:
    """An assertion's text with runs of one character (a 5000-character name) shortened."""
    return re.sub(r"(.)\1{40,}", lambda m: m.group(1) * 5 + f"...({len(m.group(0))} x)", str(e))[-3000:]


# -- the tests --------------------------------------------------------------------------------------------

FAST_VALIDATE = range(0, 120)
HEAVY = ("spin_up_beam_fourth_order", "two_link_arm")   # seconds of modes each: parsed only in the fast subset
SLOW_VALIDATE = range(1000, 1600)
RUN_SEEDS = [s for s in range(5000, 6000) if EXAMPLES[s % len(EXAMPLES)].stem == "two_mass"]


@pytest.mark.parametrize("seed", FAST_VALIDATE)
def test_fuzz_validation(seed):
    example, text, what = make_case(seed)
    try:
        check_validation(text, example.parent, build_bodies=example.stem not in HEAVY)
    except AssertionError as e:
        pytest.fail(f"{what[:300]}: {_short(e)}")


@pytest.mark.slow
@pytest.mark.parametrize("seed", SLOW_VALIDATE)
def test_fuzz_validation_slow(seed):
    example, text, what = make_case(seed)
    try:
        check_validation(text, example.parent)
    except AssertionError as e:
        pytest.fail(f"{what[:300]}: {_short(e)}")


def _run_case(seed, tmp_path):
    example, text, what = make_case(seed)
    text = text.replace("t_end: 10.0", "t_end: 1.0")           # keep the runs short
    try:
        check_run(text, tmp_path)
    except AssertionError as e:
        pytest.fail(f"{what[:300]}: {_short(e)}")


@pytest.mark.parametrize("seed", RUN_SEEDS[:3])
def test_fuzz_run(seed, tmp_path):
    _run_case(seed, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("seed", RUN_SEEDS[3:63])
def test_fuzz_run_slow(seed, tmp_path):
    _run_case(seed, tmp_path)


def main(argv=None) -> int:
    """Print the counts of a fuzz run (validation cases and in-process runs)."""
    import argparse
    import tempfile
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=len(SLOW_VALIDATE))
    ap.add_argument("--runs", type=int, default=60)
    args = ap.parse_args(argv)
    os.environ.setdefault("SYMFLEX_CACHE", tempfile.mkdtemp(prefix="symflex-fuzz-cache-"))
    counts, broken = Counter(), []
    for seed in list(SLOW_VALIDATE)[:args.cases]:
        example, text, what = make_case(seed)
        try:
            counts["validate " + check_validation(text, example.parent)[0]] += 1
        except AssertionError as e:
            counts["validate BROKEN"] += 1
            broken.append(f"{what}: {str(e)[-400:]}")
    for seed in RUN_SEEDS[3:3 + args.runs]:
        example, text, what = make_case(seed)
        with tempfile.TemporaryDirectory() as tmp:
            try:
                counts["run " + check_run(text.replace("t_end: 10.0", "t_end: 1.0"), Path(tmp))[0]] += 1
            except AssertionError as e:
                counts["run BROKEN"] += 1
                broken.append(f"{what}: {str(e)[-400:]}")
    for k in sorted(counts):
        print(f"{k:20s} {counts[k]:5d}")
    print(f"{'total':20s} {sum(counts.values()):5d}")
    for b in broken:
        print("BROKEN", b)
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
