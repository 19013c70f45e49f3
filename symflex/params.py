"""The parameter vector's layout: typed entries, from which names, values and slices all follow.

Every number that travels at run time (so that one build serves any body of the same
structure, and sweeps change numbers without a rebuild) is an entry of ``p``. An entry says
what it is; nothing is ever parsed back from a name:

==================  ===================================================================
kind                value
==================  ===================================================================
invariant           an invariant entry of a body (``key``: its name, e.g. ``J0_xx``)
damping             an entry C[i, j] of a body's modal damping matrix (``index`` (i, j))
point               a material point's data (``key``: the point, ``field``: r | u | th | w
                    | q, ``index``: mode indices, ``axis``)
parameter           a scene parameter (``key``)
gravity             a component of the gravity vector (``axis``)
loop_stabilization  the loop joints' Baumgarte rate
==================  ===================================================================

Display names (the manifest, the FMU's ``p.<name>`` variables, the C name table) are made
here from the entries, prefixed ``<body>.`` in scenes of several bodies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layout import sorted_indices

AXES = "xyz"


@dataclass(frozen=True)
class ParamEntry:
    """One entry of the parameter vector (see the module docstring)."""

    kind: str
    name: str
    body: str = ""
    key: str = ""
    field: str = ""
    index: tuple = ()
    axis: int = -1

    def to_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "body": self.body, "key": self.key, "field": self.field,
                "index": list(self.index), "axis": self.axis}

    @staticmethod
    def from_dict(d: dict) -> "ParamEntry":
        return ParamEntry(d["kind"], d["name"], d["body"], d["key"], d["field"], tuple(d["index"]), d["axis"])


def point_entries(body: str, prefix: str, pt: str, n: int, order: int = 0) -> list[ParamEntry]:
    """A material point's block: position r, mode displacements u and rotations th, with ``order``
    >= 2 its second-order displacements w_ij (u = r + U eta + 1/2 eta^T w eta) and with ``order`` 4
    its fourth-order ones q_ijkl (sorted indices)."""
    def e(fld, label, index, a):
        return ParamEntry("point", f"{prefix}{pt}.{label}_{AXES[a]}", body, pt, fld, index, a)
    out = [e("r", "r", (), a) for a in range(3)]
    out += [e("u", f"u{i+1}", (i,), a) for i in range(n) for a in range(3)]
    out += [e("th", f"th{i+1}", (i,), a) for i in range(n) for a in range(3)]
    if order >= 2:
        out += [e("w", f"w{i+1}_{j+1}", (i, j), a) for i in range(n) for j in range(n) for a in range(3)]
    if order >= 4:
        out += [e("q", "q" + "_".join(str(i + 1) for i in ix), ix, a) for ix in sorted_indices(n, 4) for a in range(3)]
    return out


def point_size(n: int, order: int = 0) -> int:
    """The length of a point's block (``point_entries``)."""
    return 3 + 6 * n + (3 * n * n if order >= 2 else 0) + (3 * len(sorted_indices(n, 4)) if order >= 4 else 0)


def body_entries(body: str, prefix: str, invariant_names, n: int, damped: bool) -> list[ParamEntry]:
    """A body's own block: its invariant entries, then (damped bodies) its damping matrix, row by row."""
    out = [ParamEntry("invariant", prefix + k, body, k) for k in invariant_names]
    if damped:
        out += [ParamEntry("damping", f"{prefix}C_{i+1}_{j+1}", body, "", "", (i, j)) for i in range(n) for j in range(n)]
    return out


def scene_entries(scene) -> list[ParamEntry]:
    """The scene-level entries: parameters, gravity (if any), the loop stabilization (if loops)."""
    out = [ParamEntry("parameter", f"param.{k}", key=k) for k in scene.parameters]
    if any(scene.gravity):
        out += [ParamEntry("gravity", f"g_{AXES[a]}", axis=a) for a in range(3)]
    if scene.loops:
        out.append(ParamEntry("loop_stabilization", "loop_stabilization"))
    return out


@dataclass(frozen=True)
class ParameterLayout:
    """The ordered entries of ``p`` with lookups by meaning (never by parsing a name)."""

    entries: tuple

    @property
    def names(self) -> tuple:
        return tuple(e.name for e in self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def indices(self, pred) -> list[int]:
        return [i for i, e in enumerate(self.entries) if pred(e)]

    def body_block(self, body: str) -> list[int]:
        """Indices of a body's own entries (invariants, damping), in order."""
        return self.indices(lambda e: e.body == body and e.kind in ("invariant", "damping"))

    def point_block(self, body: str, pt: str) -> list[int]:
        return self.indices(lambda e: e.kind == "point" and e.body == body and e.key == pt)

    def parameter(self, key: str) -> int:
        return self.indices(lambda e: e.kind == "parameter" and e.key == key)[0]

    def gravity(self) -> list[int]:
        return self.indices(lambda e: e.kind == "gravity")

    def loop_stabilization(self) -> int:
        return self.indices(lambda e: e.kind == "loop_stabilization")[0]

    def to_list(self) -> list:
        return [e.to_dict() for e in self.entries]

    @staticmethod
    def from_list(rows) -> "ParameterLayout":
        return ParameterLayout(tuple(ParamEntry.from_dict(r) for r in rows))


def unique_names(entries: list[ParamEntry]) -> tuple:
    """The entries with display names made unique: a material point whose name collides with
    another entry's (a point named ``param``, say) is shown as ``<body>.point.<name>...``."""
    seen = {}
    for e in entries:
        seen[e.name] = seen.get(e.name, 0) + 1
    out = []
    for e in entries:
        if seen[e.name] > 1 and e.kind == "point":
            e = ParamEntry(e.kind, f"point:{e.name}", e.body, e.key, e.field, e.index, e.axis)
        out.append(e)
    names = [e.name for e in out]
    dup = sorted({nm for nm in names if names.count(nm) > 1})
    if dup:
        raise ValueError(f"parameter vector: duplicate entry names {dup}")
    return tuple(out)


def entry_value(e: ParamEntry, parts: dict, scene) -> float:
    """The number of one entry; ``parts``: body name -> BodyPart (entries, body, damping)."""
    if e.kind == "parameter":
        return float(scene.parameters[e.key])
    if e.kind == "gravity":
        return float(scene.gravity[e.axis])
    if e.kind == "loop_stabilization":
        return float(scene.loop_stabilization)
    part = parts[e.body]
    if e.kind == "invariant":
        return float(part.entries[e.key])
    if e.kind == "damping":
        return float(part.damping[e.index])
    mp = part.body.points[e.key]
    arr = {"r": mp.position, "u": mp.modes, "th": mp.rotations, "w": mp.second_order, "q": mp.fourth_order}[e.field]
    return float(np.asarray(arr)[e.index + (e.axis,)])


def parameter_values(layout: ParameterLayout, parts: dict, scene) -> np.ndarray:
    """The numeric parameter vector in layout order."""
    return np.array([entry_value(e, parts, scene) for e in layout.entries], dtype=float)
