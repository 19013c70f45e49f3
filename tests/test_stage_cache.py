"""The body-stage cache of ``pipeline.prepare`` (symflex.stage_cache, symflex.body_stage): a second
prepare of an unchanged scene loads each body's stage instead of recomputing it, bit for bit; a
corrupted entry is detected and recomputed; any change to a number of the body's block changes the key."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import symflex.bodies as bodies
from symflex.body_stage import stage_directory
from symflex.pipeline import prepare
from symflex.scene import parse_scene
from symflex.stage_cache import Unkeyable, canonical, stage_key

BEAM = """
name: stage_beam
bodies:
  - name: beam
    beam: {length: 2.0, E: 7.0e+10, rho: 2700.0, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y],
           modes: 2, geometric_stiffening: true}
    frame: attached
planar: true
motion: {type: prescribed, axis: [0, 0, 1], angle: "0.5*t^2"}
outputs:
  tip: {kind: deflection, point: tip, component: y}
simulation: {t_end: 1.0, n_output: 11, integrator: rk, rk_steps: 4}
"""

LUMPED = """
name: stage_lumped
bodies:
  - name: dumbbell
    lumped: {masses: [1.0, 2.0], positions: [[0, 0], [1, 0]], names: [a, b], springs: [[a, b, 400.0]]}
    frame: buckens
planar: true
initial: {angular_velocity: [0, 0, 6.0], modes: [0.02]}
outputs:
  stretch: {kind: elongation, points: [a, b]}
simulation: {t_end: 1.0, n_output: 11}
"""


def _identical(a, b, path="") -> None:
    """a and b hold the same values bit for bit (arrays: dtype, shape and bytes; floats: equal or both nan)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), path
        for f in dataclasses.fields(a):
            _identical(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, path
        assert a.tobytes() == b.tobytes(), path
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _identical(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _identical(x, y, f"{path}[{i}]")
    else:
        assert type(a) is type(b), (path, a, b)
        assert a == b or (a != a and b != b), (path, a, b)


def _same_prep(p, q) -> None:
    assert p.digest == q.digest
    for a, b in zip(p.parts, q.parts, strict=True):
        _identical(a.body, b.body, "body")
        _identical(a.invariants, b.invariants, "invariants")
        _identical(a.entries, b.entries, "entries")
        assert a.structure == b.structure


def _entries(cache):
    return sorted(stage_directory(cache).glob("*.json"))


@pytest.mark.parametrize("text", [BEAM, LUMPED], ids=["beam", "lumped"])
def test_second_prepare_reuses_the_stage_bit_for_bit(tmp_path, monkeypatch, text):
    scene = parse_scene(text)
    fresh = prepare(scene, cache=False)                  # computed, nothing stored
    assert set(fresh.stage_cache.values()) == {"off"}
    assert not stage_directory(tmp_path).exists() or not _entries(tmp_path)
    first = prepare(scene, cache=tmp_path)
    assert set(first.stage_cache.values()) == {"miss"}
    assert len(_entries(tmp_path)) == 1
    _same_prep(fresh, first)

    def no_build(*a, **k):                               # a hit never builds the body
        raise AssertionError("the body was rebuilt")
    monkeypatch.setattr(bodies, "build_body", no_build)
    second = prepare(scene, cache=tmp_path)
    assert set(second.stage_cache.values()) == {"hit"}
    _same_prep(fresh, second)
    with pytest.raises(AssertionError, match="rebuilt"):  # (the patch is live: without the cache it fires)
        prepare(scene, cache=False)


def _corrupt_npz(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _truncate_npz(path):
    path.write_bytes(path.read_bytes()[:100])


def _other_key(path):
    meta = json.loads(path.read_text())
    meta["key"] = "0" * 64
    path.write_text(json.dumps(meta))


def _broken_json(path):
    path.write_text(path.read_text()[:-40])


def _wrong_shape(path):       # a consistent file pair whose description does not fit the arrays
    meta = json.loads(path.read_text())
    name = next(iter(meta["arrays"]))
    meta["arrays"][name][2] = [10 ** 9]
    path.write_text(json.dumps(meta))


@pytest.mark.parametrize("damage", [_corrupt_npz, _truncate_npz, _other_key, _broken_json, _wrong_shape])
def test_a_damaged_entry_is_detected_and_recomputed(tmp_path, caplog, damage):
    scene = parse_scene(BEAM)
    fresh = prepare(scene, cache=False)
    prepare(scene, cache=tmp_path)
    (meta,) = _entries(tmp_path)
    damage(meta.with_suffix(".npz") if damage in (_corrupt_npz, _truncate_npz) else meta)
    with caplog.at_level("WARNING", logger="symflex.stage_cache"):
        again = prepare(scene, cache=tmp_path)
    assert again.stage_cache == {"beam": "miss"}
    assert "unusable entry" in caplog.text
    _same_prep(fresh, again)
    assert prepare(scene, cache=tmp_path).stage_cache == {"beam": "hit"}   # rewritten whole


def _key(text):
    scene = parse_scene(text)
    return stage_key("body", {"spec": scene.bodies[0], "planar": scene.planar, "keep": None}, code="c")


@pytest.mark.parametrize("old, new", [("E: 7.0e+10", "E: 7.0000001e+10"), ("length: 2.0", "length: 2.5"),
                                      ("modes: 2", "modes: 3"), ("[y]", "[z]"),
                                      ("geometric_stiffening: true", "geometric_stiffening: false"),
                                      ("ends: clamped-free", "ends: pinned-free")])
def test_changing_the_body_block_changes_the_key(tmp_path, old, new):
    assert old in BEAM
    assert _key(BEAM) != _key(BEAM.replace(old, new))
    if new != "[z]":                                     # (z-plane modes fail the planar check)
        prepare(parse_scene(BEAM), cache=tmp_path)
        assert prepare(parse_scene(BEAM.replace(old, new)), cache=tmp_path).stage_cache == {"beam": "miss"}


def test_the_key_ignores_what_the_stage_does_not_read_and_holds_the_code(tmp_path):
    other = BEAM.replace("t_end: 1.0", "t_end: 2.0").replace('"0.5*t^2"', '"0.25*t^2"')
    assert _key(BEAM) == _key(other)
    prepare(parse_scene(BEAM), cache=tmp_path)
    assert prepare(parse_scene(other), cache=tmp_path).stage_cache == {"beam": "hit"}
    scene = parse_scene(BEAM)
    inputs = {"spec": scene.bodies[0], "planar": True, "keep": None}
    assert stage_key("body", inputs, code="a") != stage_key("body", inputs, code="b")
    assert stage_key("body", inputs, code="a") != stage_key("body", dict(inputs, planar=False), code="a")
    assert stage_key("body", inputs, code="a") != stage_key("body", dict(inputs, keep=(0,)), code="a")


def test_the_frame_enters_the_key():
    scene = parse_scene(LUMPED)
    spec = scene.bodies[0]
    keys = {stage_key("body", {"spec": dataclasses.replace(spec, frame=f), "planar": True, "keep": None}, code="c")
            for f in ("attached", "centroidal", "buckens", "tisserand")}
    assert len(keys) == 4


def test_canonical_tells_values_apart_and_refuses_unknown_types(tmp_path):
    assert canonical(1) != canonical(1.0) != canonical(True)
    assert canonical(0.0) != canonical(-0.0)
    assert canonical(np.array([1.0, 2.0])) != canonical(np.array([1.0, np.nextafter(2.0, 3.0)]))
    assert canonical(np.zeros((2, 3))) != canonical(np.zeros((3, 2)))
    f = tmp_path / "m.npz"
    f.write_bytes(b"one")
    a = canonical(f)
    f.write_bytes(b"two")
    assert canonical(f) != a                             # a named file enters by its content
    with pytest.raises(Unkeyable):
        canonical(object())


def test_an_entry_is_the_same_bytes_each_time_it_is_written(tmp_path):
    """Concurrent writers of one entry write the same files (no time stamps inside), so that a reader never
    pairs one writer's .json with another's different .npz."""
    scene = parse_scene(BEAM)
    prepare(scene, cache=tmp_path / "a")
    prepare(scene, cache=tmp_path / "b")
    (a,), (b,) = _entries(tmp_path / "a"), _entries(tmp_path / "b")
    assert a.name == b.name
    assert a.with_suffix(".npz").read_bytes() == b.with_suffix(".npz").read_bytes()
