"""The stages from a scene to a simulation, each one importable.

::

    scene -> prepare()  body, frame basis, invariants, structure, content hash   (numpy only)
          -> derive()   sympy equations per frame                               (sympy)
          -> lower()    CasADi functions                                        (casadi)
          -> generate() C project; compile -> shared library                    (cc)
          -> simulate() integrator over the compiled functions                  (IDAS/CVODES/RK)

``build`` skips derivation, generation and compilation when a library with
the same content hash exists in the cache: the hash covers everything that
shapes the code (structure, motion, loads, outputs, templates, versions) but
not the numbers, which travel in the parameter vector.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .bodies import build_body
from .bodies.base import ModalBody
from .frames import transform_body
from .invariants import Invariants, compute_invariants
from .layout import Structure, free_entries, numeric_entries, zero_pattern
from .scene import Scene
from .validate import SceneError

log = logging.getLogger(__name__)

_CODE_MODULES = ("equations.py", "layout.py", "lower.py", "model.py", "codegen.py", "frames.py")


@dataclass(frozen=True)
class Prepared:
    """The numeric stage of a scene: everything but the symbolic work."""

    scene: Scene
    body: ModalBody
    invariants: Invariants
    structure: Structure
    entries: dict
    damping: np.ndarray | None
    digest: str
    timings: dict = field(default_factory=dict)

    @property
    def model_name(self) -> str:
        return self.scene.name


def cache_root() -> Path:
    env = os.environ.get("SYMFLEX_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "symflex"


def _check_planar(body: ModalBody, scene: Scene) -> None:
    scale = max(np.abs(body.nodes).max(), 1e-300)
    if np.abs(body.nodes[:, 2]).max() > 1e-12 * scale:
        raise SceneError("planar: true needs a body in the xy plane (all nodes at z = 0)")
    if body.n_modes and np.abs(body.modes[:, :, 2]).max() > 1e-12 * max(np.abs(body.modes).max(), 1e-300):
        raise SceneError("planar: true needs in-plane modes; this body has out-of-plane (z) mode components "
                         "(for a beam, use planes: [y])")


def _check_points(body: ModalBody, scene: Scene) -> None:
    for o in scene.outputs:
        for pt in ([o.point] if o.point else []) + list(o.points):
            if pt not in body.points:
                raise SceneError(f"outputs.{o.name}: unknown point {pt!r}; the body has "
                                 f"{', '.join(sorted(body.points)) or 'no named points'}")
    for i, ld in enumerate(scene.loads):
        if ld.point and ld.point not in body.points:
            raise SceneError(f"loads[{i}].point: unknown point {ld.point!r}; the body has "
                             f"{', '.join(sorted(body.points))}")


def _check_mode_counts(scene: Scene, n: int) -> None:
    for key in ("modes", "mode_rates"):
        vals = getattr(scene.initial, key)
        if len(vals) > n:
            raise SceneError(f"initial.{key}: the body has {n} modes, got {len(vals)} values")
    for o in scene.outputs:
        if o.kind == "modal" and o.mode > n:
            raise SceneError(f"outputs.{o.name}.mode: the body has {n} modes, got {o.mode}")


def content_digest(scene: Scene, structure: Structure, opt_level: str | None = None) -> str:
    """Hash of everything that shapes the generated code."""
    import casadi as ca

    from .codegen import template_digest
    from .model import model_kind, point_names
    here = Path(__file__).parent
    code = hashlib.sha256(b"".join((here / m).read_bytes() for m in _CODE_MODULES)).hexdigest()
    key = {
        "symflex": __version__, "casadi": ca.__version__, "templates": template_digest(), "code": code,
        "structure": structure.key(), "kind": model_kind(scene), "motion": repr(scene.motion),
        "loads": repr(scene.loads), "outputs": repr(scene.outputs), "parameters": list(scene.parameters),
        "gravity": bool(any(scene.gravity)), "damping": scene.body.damping_ratio > 0,
        "points": point_names(scene), "opt": opt_level or scene.opt_level, "name": scene.name,
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def prepare(scene: Scene) -> Prepared:
    """Build the body, change to the frame's basis, compute invariants and the structure."""
    tic = time.perf_counter()
    spec = scene.body
    body = build_body(spec)
    if scene.planar:
        _check_planar(body, scene)
    axes = (2,) if scene.planar else (0, 1, 2)
    try:
        body, caxes = transform_body(body, spec.frame, axes)
        inv = compute_invariants(body)
    except ValueError as e:
        raise SceneError(f"bodies[0].frame: {spec.frame}: {e}") from None
    if spec.frame == "tisserand" and not caxes:
        raise SceneError("bodies[0].frame: tisserand needs a body with rotational inertia in its nodes")
    _check_points(body, scene)
    _check_mode_counts(scene, inv.n_modes - len(caxes))
    structure = Structure(inv.n_modes, spec.frame, scene.planar, zero_pattern(inv), tuple(caxes),
                          inv.second_order)
    if not scene.planar and scene.motion.kind == "free":
        ev = np.linalg.eigvalsh(inv.J0)
        if ev.min() <= 1e-10 * ev.max():
            raise SceneError("bodies[0]: the rigid inertia J0 is singular (a body on a line has no inertia about "
                             "its axis), so the 3-D mass matrix is singular; use planar: true, or give the body "
                             "rotary inertia (a beam has it by default)")
    damping = None
    if spec.damping_ratio > 0:
        from .model import modal_damping
        damping = modal_damping(inv.Me, inv.K, spec.damping_ratio)
    digest = content_digest(scene, structure)
    return Prepared(scene, body, inv, structure, numeric_entries(inv), damping, digest,
                    {"prepare_s": time.perf_counter() - tic})


def parameter_vector(prep: Prepared, layout) -> np.ndarray:
    from .model import parameter_values
    return parameter_values(layout, prep.entries, prep.body, prep.scene, prep.damping)


@dataclass(frozen=True)
class Build:
    """A compiled model in a directory, with its manifest."""

    directory: Path
    library: Path
    manifest: dict
    reused: bool
    timings: dict


def derive(prep: Prepared):
    from .equations import derive as _derive
    return _derive(prep.structure)


def generate(prep: Prepared, directory: Path, progress=None, eqs=None):
    """Derive, lower and write the C project; returns (bundle, equations, timings)."""
    from .codegen import generate as _generate
    from .model import build_model
    say = progress or (lambda msg: None)
    timings = {}
    tic = time.perf_counter()
    if eqs is None:
        say(f"deriving equations ({prep.structure.frame} frame, {prep.structure.n_modes} modes) with sympy")
        eqs = derive(prep)
    timings["derive_s"] = time.perf_counter() - tic
    tic = time.perf_counter()
    say("lowering to CasADi")
    model = build_model(prep.model_name, eqs, prep.scene)
    timings["lower_s"] = time.perf_counter() - tic
    tic = time.perf_counter()
    say(f"generating C into {directory}")
    import casadi as ca
    manifest = {"digest": prep.digest, "symflex": __version__, "casadi": ca.__version__,
                "structure": prep.structure.key(),
                "opt_level": prep.scene.opt_level, "counts": eqs.counts, "scene": prep.scene.name}
    bundle = _generate(model, directory, manifest)
    timings["generate_s"] = time.perf_counter() - tic
    return bundle, eqs, timings


def build(prep: Prepared, cache: Path | None = None, progress=None) -> Build:
    """The compiled library for ``prep``, reused from the cache when the hash matches."""
    from .codegen import compile_bundle
    say = progress or (lambda msg: None)
    cache = Path(cache) if cache else cache_root()
    d = cache / f"{prep.model_name}-{prep.digest[:16]}"
    lib = d / f"lib{prep.model_name}.so"
    mf = d / "manifest.json"
    if lib.is_file() and mf.is_file():
        manifest = json.loads(mf.read_text())
        if manifest.get("digest") == prep.digest:
            say(f"reusing build {d}")
            return Build(d, lib, manifest, True, {})
    bundle, _, timings = generate(prep, d, progress)
    tic = time.perf_counter()
    say(f"compiling ({prep.scene.opt_level}, {bundle.manifest['c_bytes'] / 1024:.0f} kB of C)")
    compile_bundle(bundle, prep.scene.opt_level)
    timings["compile_s"] = time.perf_counter() - tic
    return Build(d, bundle.library, bundle.manifest, False, timings)
