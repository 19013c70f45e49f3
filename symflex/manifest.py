"""The build manifest: what a generated C project (and its compiled library) holds.

``codegen.generate`` writes a :class:`Manifest` as ``manifest.json`` next to the C;
``pipeline.build`` adds the size and SHA-256 of the compiled library
(:meth:`Manifest.with_library`) and trusts a cached directory only when they
still match (``symflex.cache.verify_library``). The JSON keys are the field
names; ``to_json`` is deterministic (sorted keys, two-space indent), and the
library fields are written only once a library was compiled, so a project
without one (``generated/``) stays byte-identical between runs.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .model import Layout

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_SEQ = (list, tuple)


class FrozenDict(Mapping):
    """An immutable, hashable mapping (nested values frozen: dicts to ``FrozenDict``, lists to tuples)."""

    __slots__ = ("_data",)

    def __init__(self, items: Mapping | tuple = ()) -> None:
        object.__setattr__(self, "_data", {k: _freeze(v) for k, v in dict(items).items()})

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._data.items())))

    def __setattr__(self, name, value):
        raise AttributeError("FrozenDict is immutable")

    def __reduce__(self):
        return FrozenDict, (self._data,)

    def __repr__(self) -> str:
        return f"FrozenDict({self._data!r})"

    def to_dict(self) -> dict:
        """A plain (JSON-ready) deep copy: nested mappings as dicts, tuples as lists."""
        return _thaw(self._data)


def _freeze(v):
    if isinstance(v, Mapping):
        return v if isinstance(v, FrozenDict) else FrozenDict(v)
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v):
    """The JSON form of a value: mappings to dicts, tuples to lists, rows to their dicts."""
    if isinstance(v, Mapping):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_thaw(x) for x in v]
    if hasattr(v, "to_dict"):
        return v.to_dict()
    return v


class _ByKey:
    """Read-only ``obj["key"]`` / ``obj.get("key")`` by JSON key, for code written against the dict manifest."""

    __iter__ = None   # not a sequence: ``__getitem__`` takes keys

    def __getitem__(self, key: str):
        if key in {f.name for f in fields(self)} - {"extra"}:
            return getattr(self, key)
        extra = getattr(self, "extra", {})
        if key in extra:
            return extra[key]
        raise KeyError(key)

    def get(self, key: str, default=None):
        try:
            return self[key]
        except KeyError:
            return default


def _need(d: Mapping, key: str, where: str, kind, optional: bool = False, default=None):
    """``d[key]`` checked to be of ``kind``; a ``ValueError`` naming ``where.key`` otherwise."""
    name = f"{where}.{key}" if where else key
    if key not in d:
        if optional:
            return default
        raise ValueError(f"manifest: missing key {name!r}")
    v = d[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if not isinstance(v, kinds) or (isinstance(v, bool) and bool not in kinds):
        want = " or ".join(k.__name__ for k in kinds)
        raise ValueError(f"manifest: key {name!r} must be {want}, got {type(v).__name__} {v!r:.60}")
    return v


@dataclass(frozen=True)
class Port(_ByKey):
    """One input or output of an exported function."""

    name: str
    size: int

    def to_dict(self) -> dict:
        return {"name": self.name, "size": self.size}

    @staticmethod
    def from_dict(d, where: str) -> "Port":
        if not isinstance(d, Mapping):
            raise ValueError(f"manifest: key {where!r} must be an object, got {type(d).__name__}")
        return Port(_need(d, "name", where, str), _need(d, "size", where, int))


_ROW_INTS = ("sz_arg", "sz_res", "sz_iw", "sz_w", "instructions")


@dataclass(frozen=True)
class FunctionRow(_ByKey):
    """One exported function: its C name, whether the wrapper exports it, ports and work sizes."""

    key: str
    c_name: str
    wrap: bool
    inputs: tuple
    outputs: tuple
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int
    instructions: int

    def to_dict(self) -> dict:
        d = {"key": self.key, "c_name": self.c_name, "wrap": self.wrap,
             "inputs": [p.to_dict() for p in self.inputs], "outputs": [p.to_dict() for p in self.outputs]}
        d.update({k: getattr(self, k) for k in _ROW_INTS})
        return d

    @staticmethod
    def from_dict(d, where: str) -> "FunctionRow":
        if not isinstance(d, Mapping):
            raise ValueError(f"manifest: key {where!r} must be an object, got {type(d).__name__}")
        ports = {k: tuple(Port.from_dict(p, f"{where}.{k}[{i}]") for i, p in enumerate(_need(d, k, where, _SEQ)))
                 for k in ("inputs", "outputs")}
        return FunctionRow(_need(d, "key", where, str), _need(d, "c_name", where, str),
                           _need(d, "wrap", where, bool), ports["inputs"], ports["outputs"],
                           *(_need(d, k, where, int) for k in _ROW_INTS))


_STRINGS = ("digest", "symflex", "casadi", "scene", "name", "opt_level", "opt_level_used", "jacobians")


@dataclass(frozen=True)
class Manifest(_ByKey):
    """The manifest of a generated C project, frozen.

    Attributes
    ----------
    digest : str
        Content hash of the scene's code-shaping inputs (``pipeline.content_digest``).
    symflex, casadi : str
        Versions that generated the code.
    scene, name : str
        Scene name and model (C prefix) name.
    opt_level, opt_level_used : str
        Optimisation level the scene asked for (``auto`` or a flag) and the flag the Makefile uses.
    jacobians : str
        ``symbolic`` (``jac_*`` functions exported) or ``finite_difference``.
    structure : FrozenDict
        ``Structure.key()`` of the (first) body.
    counts : FrozenDict
        Operation and term counts of the sympy equations (as ``pipeline.generate`` gives them).
    layout : symflex.model.Layout
        Names of the entries of x, z, p and y (JSON: ``Layout.to_dict()``).
    functions : tuple of FunctionRow
        The exported functions, sorted by key.
    files : tuple of str
        Files of the C project, sorted.
    c_bytes : int
        Size of the CasADi C source.
    library_size : int
        Size in bytes of the compiled library; 0 before compilation.
    library_sha256 : str
        SHA-256 of the compiled library; empty before compilation.
    extra : FrozenDict
        Keys this version does not know, kept so that they round-trip.
    """

    digest: str
    symflex: str
    casadi: str
    scene: str
    name: str
    opt_level: str
    opt_level_used: str
    jacobians: str
    structure: FrozenDict
    counts: FrozenDict
    layout: "Layout"
    functions: tuple
    files: tuple
    c_bytes: int
    library_size: int = 0
    library_sha256: str = ""
    extra: FrozenDict = FrozenDict()

    @property
    def library_file(self) -> str:
        """File name of the compiled library, ``lib<name>.so``."""
        return f"lib{self.name}.so"

    def function(self, key: str) -> FunctionRow:
        """The row of the function ``key`` (``dae``, ``force``, ``jac_dae``, ...)."""
        for row in self.functions:
            if row.key == key:
                return row
        raise KeyError(f"the model {self.name} has no function {key!r}; it has "
                       f"{', '.join(r.key for r in self.functions)}")

    def with_library(self, path: str | Path) -> "Manifest":
        """A copy recording the size and SHA-256 of the compiled library at ``path``."""
        path = Path(path)
        return replace(self, library_size=path.stat().st_size, library_sha256=file_sha256(path))

    def to_dict(self) -> dict:
        """The JSON form: plain dicts and lists; library fields only when set."""
        d = {k: _thaw(v) for k, v in self.extra.items()}
        for f in fields(self):
            if f.name not in ("extra", "library_size", "library_sha256"):
                d[f.name] = _thaw(getattr(self, f.name))
        if self.library_sha256:
            d.update(library_size=self.library_size, library_sha256=self.library_sha256)
        return d

    def to_json(self) -> str:
        """Deterministic JSON text (sorted keys, two-space indent, final newline)."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n"

    @staticmethod
    def from_json(text: str) -> "Manifest":
        """Parse ``manifest.json``; a ``ValueError`` naming the bad or missing key if malformed."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"manifest: not valid JSON: {e}") from None
        return Manifest.from_dict(d)

    @staticmethod
    def from_dict(d: Mapping) -> "Manifest":
        """The manifest of a JSON-form dict (see ``from_json``)."""
        if not isinstance(d, Mapping):
            raise ValueError(f"manifest: must be a JSON object, got {type(d).__name__}")
        strs = {k: _need(d, k, "", str) for k in _STRINGS}
        counts = _need(d, "counts", "", Mapping)
        funcs = tuple(FunctionRow.from_dict(r, f"functions[{i}]")
                      for i, r in enumerate(_need(d, "functions", "", _SEQ)))
        files = tuple(_need(d, "files", "", _SEQ))
        if not all(isinstance(f, str) for f in files):
            raise ValueError("manifest: key 'files' must be a list of file names")
        size = _need(d, "library_size", "", int, optional=True, default=0)
        sha = _need(d, "library_sha256", "", str, optional=True, default="")
        if ("library_size" in d) != ("library_sha256" in d) or (sha and not _SHA256.match(sha)) or size < 0:
            raise ValueError("manifest: keys 'library_size' and 'library_sha256' must come together, "
                             "a size >= 0 and a hex SHA-256")
        known = {f.name for f in fields(Manifest)} - {"extra"}
        return Manifest(**strs, structure=FrozenDict(_need(d, "structure", "", Mapping)),
                        counts=FrozenDict(counts), layout=_layout(_need(d, "layout", "", Mapping)),
                        functions=funcs, files=files, c_bytes=_need(d, "c_bytes", "", int),
                        library_size=size, library_sha256=sha,
                        extra=FrozenDict({k: v for k, v in d.items() if k not in known}))


def _layout(d: Mapping) -> "Layout":
    from .model import Layout
    try:
        lay = Layout.from_dict(d)
    except KeyError as e:
        raise ValueError(f"manifest: missing key 'layout.{e.args[0]}'") from None
    except (AttributeError, TypeError, ValueError) as e:
        raise ValueError(f"manifest: malformed key 'layout': {e}") from None
    return lay


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()
