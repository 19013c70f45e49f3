"""The build cache: ``code_digest`` covers every code-shaping module and template, the manifest is a
frozen, validated record, and a cached library is reused only when it is the one the manifest recorded."""

import json
import logging
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from symflex.cache import EXCLUDED, code_digest, covered_modules, covered_templates, package_dir, verify_library
from symflex.manifest import FrozenDict, Manifest
from symflex.pipeline import build, prepare
from symflex.resources import templates_dir
from symflex.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent
TWO_MASS = ROOT / "examples" / "two_mass.yaml"


# ---------------------------------------------------------------------------
# code_digest
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """A copy of the package and its templates (the real files are never touched)."""
    base = tmp_path_factory.mktemp("tree")
    shutil.copytree(package_dir(), base / "symflex", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(templates_dir(), base / "templates")
    return base / "symflex", base / "templates"


def _digest_with(path: Path, extra: bytes, tree) -> str:
    """The digest of ``tree`` with ``extra`` appended to ``path``, which is then restored."""
    orig = path.read_bytes()
    path.write_bytes(orig + extra)
    try:
        return code_digest(*tree)
    finally:
        path.write_bytes(orig)


def test_the_digest_of_a_copy_is_the_installed_digest(tree):
    assert code_digest(*tree) == code_digest()
    assert len(code_digest()) == 64


def test_every_covered_module_changes_the_digest(tree):
    pkg, _ = tree
    base = code_digest(*tree)
    mods = covered_modules(pkg)
    seen = {base}
    for rel in mods:
        d = _digest_with(pkg / rel, b"\n# a comment\n", tree)
        assert d not in seen, f"{rel}: editing it does not change the digest"
        seen.add(d)
    assert code_digest(*tree) == base


def test_every_template_changes_the_digest(tree):
    _, tpl = tree
    base = code_digest(*tree)
    names = covered_templates(tpl)
    assert {"model.c.j2", "model.h.j2", "Makefile.j2"} <= set(names)
    seen = {base}
    for rel in names:
        d = _digest_with(tpl / rel, b"{# a comment #}\n", tree)
        assert d not in seen, f"template {rel}: editing it does not change the digest"
        seen.add(d)


def test_expr_subpackages_and_the_code_path_are_covered():
    mods = set(covered_modules())
    assert "expr.py" in mods
    assert {"bodies/base.py", "bodies/beam.py", "bodies/modal.py"} <= mods
    assert {"equations.py", "lower.py", "model.py", "codegen.py", "pipeline.py", "manifest.py"} <= mods
    every = {p.relative_to(package_dir()).as_posix() for p in package_dir().rglob("*.py")
             if "__pycache__" not in p.parts and not p.name.startswith(".")}
    assert mods | EXCLUDED == every, "a module is neither covered nor excluded"
    assert not mods & EXCLUDED


def test_excluded_modules_do_not_change_the_digest(tree):
    pkg, _ = tree
    base = code_digest(*tree)
    for rel in sorted(EXCLUDED):
        assert (pkg / rel).is_file(), f"EXCLUDED names {rel}, which the package no longer has"
        assert _digest_with(pkg / rel, b"\n# a comment\n", tree) == base, rel


def test_a_new_module_is_covered(tree):
    pkg, _ = tree
    base = code_digest(*tree)
    for rel in ("brand_new.py", "bodies/brand_new.py"):
        (pkg / rel).write_text("X = 1\n")
        try:
            assert code_digest(*tree) != base, rel
        finally:
            (pkg / rel).unlink()
    assert code_digest(*tree) == base


def test_file_names_and_boundaries_enter_the_digest(tmp_path):
    """The same bytes split differently between files, or under another name, hash differently."""
    def digest(files):
        pkg = tmp_path / f"p{len(list(tmp_path.iterdir()))}"
        (pkg / "t").mkdir(parents=True)
        for name, text in files.items():
            (pkg / name).write_text(text)
        return code_digest(pkg, pkg / "t")
    assert len({digest({"a.py": "xy", "b.py": ""}), digest({"a.py": "x", "b.py": "y"}),
                digest({"a.py": "", "b.py": "xy"}), digest({"c.py": "xy", "b.py": ""})}) == 4


# ---------------------------------------------------------------------------
# Manifest
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("example", ["two_mass", "free_beam"])
def test_committed_manifests_round_trip_byte_for_byte(example):
    text = (ROOT / "generated" / example / "manifest.json").read_text()
    m = Manifest.from_json(text)
    assert m.to_json() == text
    assert Manifest.from_json(m.to_json()) == m
    assert m.library_size == 0 and m.library_sha256 == ""
    assert "library_sha256" not in json.loads(m.to_json())
    assert m.function("dae").c_name == f"{m.name}_dae"
    hash(m)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    prep = prepare(load_scene(TWO_MASS))
    return prep, build(prep, cache), cache


def test_a_build_records_its_library(built):
    prep, b, _ = built
    m = b.manifest
    assert isinstance(m, Manifest) and b.reused is False
    assert m.library_size == b.library.stat().st_size > 0
    assert m.library_file == b.library.name
    assert verify_library(b.directory, m)
    on_disk = (b.directory / "manifest.json").read_text()
    assert on_disk == m.to_json()
    assert Manifest.from_json(on_disk) == m
    assert Manifest.from_json(m.to_json()) == m
    assert m.with_library(b.library) == m
    assert m.digest == prep.digest and m.layout.x and m.function("dae").inputs[1].name == "x"


def test_manifest_is_frozen_and_keeps_dict_style_reads(built):
    m = built[1].manifest
    with pytest.raises(AttributeError):
        m.digest = "x"
    with pytest.raises(TypeError):
        m.counts["total_ops"] = 0
    assert isinstance(m.counts, FrozenDict)
    assert m["name"] == m.name and m.get("nope", 3) == 3
    assert m["functions"][0]["key"] == m.functions[0].key
    with pytest.raises(KeyError, match="no function 'nope'"):
        m.function("nope")


def test_unknown_keys_round_trip():
    text = (ROOT / "generated" / "two_mass" / "manifest.json").read_text()
    d = json.loads(text)
    d["future_key"] = {"a": [1, 2]}
    m = Manifest.from_dict(d)
    assert m.extra["future_key"]["a"] == (1, 2)
    assert json.loads(m.to_json()) == d


def _bad(mutate):
    d = json.loads((ROOT / "generated" / "two_mass" / "manifest.json").read_text())
    mutate(d)
    return json.dumps(d)


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d.pop("digest"), "'digest'"),
    (lambda d: d.pop("layout"), "'layout'"),
    (lambda d: d["layout"].pop("x"), "'layout.x'"),
    (lambda d: d.update(c_bytes="many"), "'c_bytes'"),
    (lambda d: d.update(c_bytes=True), "'c_bytes'"),
    (lambda d: d["functions"][0]["inputs"][0].pop("size"), r"'functions\[0\]\.inputs\[0\]\.size'"),
    (lambda d: d["functions"][1].update(wrap="yes"), r"'functions\[1\]\.wrap'"),
    (lambda d: d.update(files=[1]), "'files'"),
    (lambda d: d.update(library_size=10), "'library_size'"),
    (lambda d: d.update(library_size=10, library_sha256="abc"), "'library_sha256'"),
])
def test_a_malformed_manifest_names_the_key(mutate, key):
    with pytest.raises(ValueError, match=key):
        Manifest.from_json(_bad(mutate))


def test_a_manifest_that_is_not_json_or_not_an_object():
    with pytest.raises(ValueError, match="not valid JSON"):
        Manifest.from_json('{"digest": ')
    with pytest.raises(ValueError, match="JSON object"):
        Manifest.from_json("[1, 2]")


# ---------------------------------------------------------------------------
# build(): reuse only a verified library
# ---------------------------------------------------------------------------
def _sans_library(m: Manifest) -> Manifest:
    """The manifest without its library fields (a recompiled library need not be byte-identical)."""
    return replace(m, library_size=0, library_sha256="")


def _copy_build(built, tmp_path) -> Path:
    """A private copy of the built cache (so each test may damage its own)."""
    _, b, cache = built
    dst = tmp_path / "cache"
    shutil.copytree(b.directory, dst / b.directory.name)
    return dst


def test_an_intact_cache_is_reused(built, tmp_path):
    prep, b, _ = built
    again = build(prep, _copy_build(built, tmp_path))
    assert again.reused is True
    assert again.manifest == b.manifest


def test_a_truncated_or_corrupted_library_is_rebuilt_and_runs(built, tmp_path, caplog):
    from symflex.run import load_model, simulate_scene
    prep, b, _ = built
    cache = _copy_build(built, tmp_path)
    lib = cache / b.directory.name / b.library.name
    data = lib.read_bytes()
    lib.write_bytes(data[:len(data) // 2])            # truncated (never loaded in this process)
    assert not verify_library(lib.parent, b.manifest)
    with caplog.at_level(logging.WARNING, logger="symflex.cache"):
        r = build(prep, cache)
    assert r.reused is False
    assert "rebuilding" in caplog.text
    assert verify_library(r.directory, r.manifest) and _sans_library(r.manifest) == _sans_library(b.manifest)
    lib = r.library                                   # same size, one byte flipped
    data = bytearray(lib.read_bytes())
    data[len(data) // 2] ^= 0xFF
    lib.write_bytes(bytes(data))
    r = build(prep, cache)
    assert r.reused is False and verify_library(r.directory, r.manifest)
    assert build(prep, cache).reused is True
    out = prep.scene.outputs[0].name
    y = simulate_scene(prep, r).output(out)
    assert load_model(r).layout == r.manifest.layout
    assert np.all(np.isfinite(y)) and len(y) == prep.scene.simulation.n_output


@pytest.mark.parametrize("damage", ["missing key", "not json", "no library fields", "other digest",
                                    "no library"])
def test_a_bad_manifest_or_missing_library_is_rebuilt(built, tmp_path, damage):
    prep, b, _ = built
    cache = _copy_build(built, tmp_path)
    d = cache / b.directory.name
    mf = d / "manifest.json"
    man = json.loads(mf.read_text())
    if damage == "missing key":
        del man["functions"]
    elif damage == "no library fields":      # as written before compilation (an interrupted build)
        del man["library_size"], man["library_sha256"]
    elif damage == "other digest":
        man["digest"] = "0" * 64
    elif damage == "no library":
        (d / b.library.name).unlink()
    mf.write_text('{"digest": "' if damage == "not json" else json.dumps(man))
    r = build(prep, cache)
    assert r.reused is False
    assert Manifest.from_json(mf.read_text()) == r.manifest
    assert _sans_library(r.manifest) == _sans_library(b.manifest)
    assert verify_library(d, r.manifest)
