"""The cache of ``pipeline.prepare``'s numeric body stage, keyed by content.

Building a body (modes by Ritz or eigen-analysis, fourth-order shapes), changing it to
its frame's basis and computing its invariants costs up to seconds for an unchanged
scene. :func:`cached` keeps such a stage in ``<build cache>/body-stages/`` as two files:

``<name>-<key>.npz``
    every array of the stage, packed into one flat array per dtype (an uncompressed ``.npz`` with
    fixed time stamps, loaded with ``allow_pickle=False``);
``<name>-<key>.json``
    the format, the full key, what it was computed from (for people), the size and SHA-256
    of the ``.npz`` and a description of the stored objects (dataclasses by field, arrays by
    name, dtype and shape).

Each file is written to a temporary name and renamed (``codegen.write_atomic``), the
``.npz`` first: a reader sees a ``.json`` only with the ``.npz`` it describes, or detects
the mismatch. An entry is used only when its ``.json`` parses, has this format and key,
the ``.npz`` has the recorded size and SHA-256, and every object rebuilds with the
recorded fields, dtypes and shapes; anything else (a truncated, corrupted or foreign
entry, a dataclass whose fields changed) is logged and recomputed, and the entry
rewritten.

The key (:func:`stage_key`) is a SHA-256 over a canonical form of the stage's inputs
(the body's whole parsed ``BodySpec``, with the content of any file it names, and the
scene flags the stage reads), :func:`symflex.cache.code_digest` (every module but those
that only read built libraries), and the numpy and scipy versions. Inputs of a type
this module cannot put in canonical form make the stage uncached (:class:`Unkeyable`),
never wrongly shared.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import logging
import re
import sys
import threading
import time
from pathlib import Path, PurePath

import numpy as np

log = logging.getLogger(__name__)

FORMAT = 1
STAGE_DIR = "body-stages"


class Unkeyable(TypeError):
    """An input or result of a stage that has no canonical form (the stage is then not cached)."""


# ----------------------------------------------------------------------------- the key
def canonical(obj):
    """A JSON-serialisable form of ``obj`` that differs for any two values a stage can tell apart.

    Floats by ``repr`` (exact, -0.0 and nan kept), arrays by dtype, shape and SHA-256 of their
    bytes, paths with the SHA-256 of the file's content, dataclasses by class and every field,
    dicts by sorted items.

    Raises
    ------
    Unkeyable
        For any other type.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return ["int", str(obj)]
    if isinstance(obj, float):
        return ["float", repr(obj)]
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise Unkeyable("an object array")
        a = np.ascontiguousarray(obj)
        return ["ndarray", a.dtype.str, list(a.shape), hashlib.sha256(a.tobytes()).hexdigest()]
    if isinstance(obj, np.generic):
        return canonical(np.asarray(obj))
    if isinstance(obj, PurePath):
        p = Path(obj)
        try:
            h = hashlib.sha256(p.read_bytes()).hexdigest()
        except OSError as e:
            h = f"unreadable: {type(e).__name__}"
        return ["file", str(p), h]
    if isinstance(obj, (tuple, list)):
        return [type(obj).__name__, [canonical(v) for v in obj]]
    if isinstance(obj, (set, frozenset)):
        return ["set", sorted((canonical(v) for v in obj), key=json.dumps)]
    if isinstance(obj, dict):
        items = [[canonical(k), canonical(v)] for k, v in obj.items()]
        return ["dict", sorted(items, key=lambda kv: json.dumps(kv[0]))]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        cls = type(obj)
        return ["dataclass", f"{cls.__module__}.{cls.__qualname__}",
                [[f.name, canonical(getattr(obj, f.name))] for f in dataclasses.fields(obj)]]
    raise Unkeyable(f"a value of type {type(obj).__name__}")


def _version(dist: str) -> str:
    """A package's version without importing it (a cached run needs no scipy): its ``__version__`` if
    imported, else the SHA-256 of its ``version.py``."""
    mod = sys.modules.get(dist)
    if mod is not None and getattr(mod, "__version__", None):
        return str(mod.__version__)
    from importlib.util import find_spec
    try:
        spec = find_spec(dist)
        origin = Path(spec.origin) if spec is not None and spec.origin else None
        return hashlib.sha256((origin.parent / "version.py").read_bytes()).hexdigest() if origin else "absent"
    except (ImportError, OSError, ValueError):
        return "unknown"


def stage_key(stage: str, inputs: dict, code: str | None = None) -> str:
    """The SHA-256 key of ``stage`` computed from ``inputs`` by this code.

    Parameters
    ----------
    stage : str
        The stage's name (a stage's results are never read as another's).
    inputs : dict
        Everything the stage's numbers depend on; put in :func:`canonical` form.
    code : str, optional
        :func:`symflex.cache.code_digest` (computed if not given).

    Raises
    ------
    Unkeyable
        If an input has no canonical form.
    """
    if code is None:
        from .cache import code_digest
        code = code_digest()
    key = {"format": FORMAT, "stage": stage, "inputs": canonical(inputs), "code": code,
           "numpy": np.__version__, "scipy": _version("scipy"), "python": list(sys.version_info[:2])}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


# ----------------------------------------------------------------------------- storing objects
def _classes() -> dict:
    from .bodies.base import MaterialPoint, ModalBody
    from .invariants import Invariants
    return {f"{c.__module__}.{c.__qualname__}": c for c in (ModalBody, MaterialPoint, Invariants)}


class _Encoder:
    """Objects to a JSON description and named arrays; objects met twice (the same array or body
    in two places) are stored once and come back as one object."""

    def __init__(self, classes: dict):
        self.classes = {c: name for name, c in classes.items()}
        self.arrays: dict = {}
        self.seen: dict = {}
        self.keep: list = []        # the objects seen (their ids stay theirs while encoding)

    def __call__(self, obj):
        if id(obj) in self.seen and not isinstance(obj, (bool, int, float, str)):
            return {"t": "ref", "i": self.seen[id(obj)]}
        if obj is None or isinstance(obj, (bool, str)) or type(obj) is int:
            return {"t": "py", "v": obj}
        if type(obj) is float:
            return {"t": "py", "v": obj}        # json keeps a float's repr: exact
        if isinstance(obj, (np.ndarray, np.generic)):
            a = np.asarray(obj)
            if a.dtype.hasobject:
                raise Unkeyable("an object array")
            name = f"a{len(self.arrays)}"
            self.arrays[name] = a
            return self._mark(obj, {"t": "array" if isinstance(obj, np.ndarray) else "scalar", "k": name,
                                    "dtype": a.dtype.str, "shape": list(a.shape)})
        if isinstance(obj, (tuple, list)):
            return self._mark(obj, {"t": type(obj).__name__, "v": [self(v) for v in obj]})
        if isinstance(obj, dict):
            if not all(isinstance(k, str) for k in obj):
                raise Unkeyable("a dict with keys other than strings")
            return self._mark(obj, {"t": "dict", "v": [[k, self(v)] for k, v in obj.items()]})
        if type(obj) in self.classes:
            return self._mark(obj, {"t": "dataclass", "cls": self.classes[type(obj)],
                                    "v": {f.name: self(getattr(obj, f.name)) for f in dataclasses.fields(obj)}})
        if type(obj).__module__.startswith("scipy.sparse"):
            import scipy.sparse as sp
            m = obj.tocsr()
            return self._mark(obj, {"t": "csr", "shape": list(m.shape), "format": obj.format,
                                    "matrix": bool(sp.isspmatrix(obj)),
                                    "v": [self(m.data), self(m.indices), self(m.indptr)]})
        raise Unkeyable(f"a value of type {type(obj).__name__}")

    def _mark(self, obj, desc: dict) -> dict:
        desc["i"] = len(self.keep)
        self.seen[id(obj)] = desc["i"]
        self.keep.append(obj)
        return desc


class _Decoder:
    def __init__(self, classes: dict, arrays):
        self.classes, self.arrays, self.made = classes, arrays, {}

    def __call__(self, d: dict):
        t = d["t"]
        if t == "py":
            return d["v"]
        if t == "ref":
            return self.made[d["i"]]
        if t in ("array", "scalar"):
            a = self.arrays[d["k"]]
            if a.dtype.str != d["dtype"] or list(a.shape) != d["shape"]:
                raise ValueError(f"array {d['k']}: {a.dtype.str} {list(a.shape)} stored, "
                                 f"{d['dtype']} {d['shape']} recorded")
            out = a if t == "array" else a[()]
        elif t in ("tuple", "list"):
            out = [self(v) for v in d["v"]]
            out = tuple(out) if t == "tuple" else out
        elif t == "dict":
            out = {k: self(v) for k, v in d["v"]}
        elif t == "dataclass":
            cls = self.classes[d["cls"]]
            names = {f.name for f in dataclasses.fields(cls)}
            if set(d["v"]) != names:
                raise ValueError(f"{d['cls']}: stored fields {sorted(d['v'])}, the class has {sorted(names)}")
            out = cls(**{k: self(v) for k, v in d["v"].items()})
        elif t == "csr":
            import scipy.sparse as sp
            data, indices, indptr = (self(v) for v in d["v"])
            make = sp.csr_matrix if d.get("matrix", True) else sp.csr_array
            out = make((data, indices, indptr), shape=tuple(d["shape"])).asformat(d["format"])
        else:
            raise ValueError(f"unknown stored type {t!r}")
        self.made[d["i"]] = out
        return out


def _pack(arrays: dict) -> tuple:
    """The arrays as one flat member per dtype (``np.load`` pays per member), and where each lies:
    name -> [member, offset, shape, order]. Values are copied exactly; a Fortran-ordered array keeps
    its order."""
    groups, layout = {}, {}
    for name, a in arrays.items():
        order = "F" if a.flags.f_contiguous and not a.flags.c_contiguous else "C"
        member = f"g_{len(groups)}" if a.dtype.str not in groups else groups[a.dtype.str][0]
        g = groups.setdefault(a.dtype.str, (member, [], [0]))
        layout[name] = [member, g[2][0], list(a.shape), order]
        g[1].append(a.ravel(order=order))
        g[2][0] += a.size
    return {m: np.concatenate(parts) for m, parts, _ in groups.values()}, layout


def _npz_bytes(members: dict) -> bytes:
    """An uncompressed ``.npz`` of ``members`` with fixed time stamps: the same arrays give the same bytes,
    so that concurrent writers of one entry write the same file."""
    import zipfile
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for name, a in members.items():
            with zf.open(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(a), allow_pickle=False)
    return buf.getvalue()


def _unpack(members: dict, layout: dict) -> dict:
    """The arrays :func:`_pack` packed (views of its members)."""
    out = {}
    for name, (member, off, shape, order) in layout.items():
        flat = members[member]
        size = int(np.prod(shape, dtype=np.int64))
        if flat.ndim != 1 or off < 0 or off + size > flat.size:
            raise ValueError(f"array {name}: {size} values at {off} do not fit member {member} ({flat.size})")
        out[name] = flat[off:off + size].reshape(shape, order=order)
    return out


# ----------------------------------------------------------------------------- entries
def _stem(directory: Path, label: str, key: str) -> Path:
    return Path(directory) / f"{re.sub(r'[^A-Za-z0-9_.-]', '_', label)[:48]}-{key[:32]}"


def load(directory: Path, label: str, key: str):
    """The stored value of ``key``, or None (no entry, or one that does not verify: the reason logged)."""
    stem = _stem(directory, label, key)
    meta_path, npz_path = stem.with_suffix(".json"), stem.with_suffix(".npz")
    if not meta_path.is_file():
        return None
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        if meta.get("format") != FORMAT or meta.get("key") != key:
            raise ValueError(f"format {meta.get('format')} / key {str(meta.get('key'))[:16]}, "
                             f"expected {FORMAT} / {key[:16]}")
        data = npz_path.read_bytes()
        rec = meta["npz"]
        if len(data) != rec["size"] or hashlib.sha256(data).hexdigest() != rec["sha256"]:
            raise ValueError(f"{npz_path.name} has {len(data)} bytes and another SHA-256 than the "
                             f"{rec['size']} bytes recorded")
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = _unpack({k: z[k] for k in z.files}, meta["arrays"])
        return _Decoder(_classes(), arrays)(meta["value"])
    except Exception as e:      # noqa: BLE001  (any fault of a cached entry means: recompute it)
        log.warning("body stage cache %s: unusable entry (%s: %s): recomputing", stem.name, type(e).__name__, e)
        return None


def store(directory: Path, label: str, key: str, value, about: dict | None = None) -> Path | None:
    """Write ``value`` as the entry of ``key`` (the ``.npz``, then the ``.json`` describing it).

    Returns the ``.json`` path, or None if the value cannot be stored (:class:`Unkeyable`) or the
    directory is not writable (logged; the run goes on uncached).
    """
    enc = _Encoder(_classes())
    try:
        desc = enc(value)
    except Unkeyable as e:
        log.info("body stage %s: not cached (%s)", label, e)
        return None
    members, layout = _pack(enc.arrays)
    data = _npz_bytes(members)
    stem = _stem(directory, label, key)
    meta = {"format": FORMAT, "key": key, "about": about or {}, "created": time.time(),
            "npz": {"file": stem.with_suffix(".npz").name, "size": len(data),
                    "sha256": hashlib.sha256(data).hexdigest()},
            "arrays": layout, "value": desc}
    pending = getattr(_LOCAL, "pending", None)
    if pending is not None:          # inside deferred(): written when the scene has passed every check
        pending.append((directory, stem, data, meta))
        return stem.with_suffix(".json")
    return _write(directory, stem, data, meta)


def _write(directory, stem: Path, data: bytes, meta: dict) -> Path | None:
    from .cache import clean_stale_temporaries
    from .codegen import write_atomic
    try:
        Path(directory).mkdir(parents=True, exist_ok=True)
        clean_stale_temporaries(directory)
        write_atomic(stem.with_suffix(".npz"), data)
        write_atomic(stem.with_suffix(".json"), json.dumps(meta, indent=1, sort_keys=True) + "\n")
    except OSError as e:
        log.warning("body stage cache %s: cannot write (%s): not cached", stem.name, e)
        return None
    return stem.with_suffix(".json")


_LOCAL = threading.local()


@contextlib.contextmanager
def deferred():
    """Entries stored inside the block are written only if it ends without an exception (a scene
    refused after its bodies were computed leaves nothing in the cache); nested blocks hand their
    entries to the outer one."""
    outer = getattr(_LOCAL, "pending", None)
    _LOCAL.pending = []
    try:
        yield
    except BaseException:
        _LOCAL.pending = outer
        raise
    mine, _LOCAL.pending = _LOCAL.pending, outer
    if outer is not None:
        outer.extend(mine)
        return
    for args in mine:
        _write(*args)


def cached(directory, stage: str, label: str, inputs: dict, compute, about: dict | None = None,
           code: str | None = None):
    """``compute()``, or its stored result for the same ``inputs`` and code.

    Parameters
    ----------
    directory : path or None
        The stage cache directory (``<build cache>/body-stages``); None: compute, store nothing.
    stage, label : str
        The stage's name (in the key) and a label for the file names and messages (the body name).
    inputs : dict
        Everything the result depends on (see :func:`stage_key`).
    compute : callable
        Makes the result (a tree of tuples, dicts, arrays, numbers, strings and the body and
        invariant dataclasses); its exceptions propagate and nothing is stored.
    about : dict, optional
        Stored with the entry for people (not read back).
    code : str, optional
        :func:`symflex.cache.code_digest`, if the caller has it (see :func:`stage_key`).

    Returns
    -------
    (value, status)
        status: ``"hit"``, ``"miss"`` (computed and stored), ``"off"`` (no directory) or
        ``"uncached"`` (an input or the result has no canonical form).
    """
    if directory is None:
        return compute(), "off"
    try:
        key = stage_key(stage, inputs, code)
    except Unkeyable as e:
        log.info("body stage %s: not cached (its inputs hold %s)", label, e)
        return compute(), "uncached"
    value = load(directory, label, key)
    if value is not None:
        log.info("body stage %s: reusing %s", label, key[:16])
        return value, "hit"
    value = compute()
    return value, "miss" if store(directory, label, key, value, about) is not None else "uncached"
