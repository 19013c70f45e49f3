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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import __version__
from .bodies import build_body
from .bodies.base import ModalBody
from .frames import transform_body
from .invariants import Invariants, compute_invariants
from .layout import Structure, numeric_entries, zero_pattern
from .scene import Scene
from .validate import SceneError

log = logging.getLogger(__name__)

_CODE_MODULES = ("equations.py", "layout.py", "lower.py", "model.py", "assembly.py", "codegen.py", "frames.py")


@dataclass(frozen=True)
class Prepared:
    """The numeric stage of a scene: everything but the symbolic work."""

    scene: Scene
    parts: tuple            # one BodyPart per body, in scene order
    digest: str
    timings: dict = field(default_factory=dict)
    effects: object = None  # EffectReport of a one-body scene (symflex.effects); None for jointed scenes
    body_effects: dict | None = None   # jointed scenes with an effects list: body name -> EffectReport

    @property
    def model_name(self) -> str:
        return self.scene.name

    # the first (for one-body scenes: the only) body
    @property
    def body(self) -> ModalBody:
        return self.parts[0].body

    @property
    def invariants(self) -> Invariants:
        return self.parts[0].invariants

    @property
    def structure(self) -> Structure:
        return self.parts[0].structure

    @property
    def entries(self) -> dict:
        return self.parts[0].entries

    @property
    def damping(self):
        return self.parts[0].damping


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


def content_digest(scene: Scene, structures, opt_level: str | None = None) -> str:
    """Hash of everything that shapes the generated code."""
    import casadi as ca

    from .codegen import template_digest
    from .assembly import points_needed
    from .model import model_kind, point_names
    here = Path(__file__).parent
    code = hashlib.sha256(b"".join((here / m).read_bytes() for m in _CODE_MODULES)).hexdigest()
    key = {
        "symflex": __version__, "casadi": ca.__version__, "templates": template_digest(), "code": code,
        "structure": [st.key() for st in structures], "kind": model_kind(scene), "motion": repr(scene.motion),
        "bodies": [repr((b.name, b.joint, b.damped)) for b in scene.bodies],
        "loads": repr(scene.loads), "outputs": repr(scene.outputs), "parameters": list(scene.parameters),
        "gravity": bool(any(scene.gravity)), "damping": scene.body.damped,
        "points": repr(points_needed(scene)) if scene.jointed else point_names(scene),
        "opt": opt_level or scene.opt_level, "name": scene.name, "jacobian": scene.jacobian,
        "loops": repr(scene.loops), "assembly": scene.assembly,
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class BodyPart:
    """One body of a scene after the numeric stage."""

    spec: object
    body: ModalBody
    invariants: Invariants
    structure: Structure
    entries: dict
    damping: np.ndarray | None


def _basis(body: ModalBody, frame: str, axes, path: str):
    try:
        body_t, caxes = transform_body(body, frame, axes)
        inv = compute_invariants(body_t)
    except ValueError as e:
        raise SceneError(f"{path}.frame: {frame}: {e}") from None
    if frame == "tisserand" and not caxes:
        raise SceneError(f"{path}.frame: tisserand needs a body with rotational inertia in its nodes")
    return body_t, caxes, inv


def _prepare_body(scene: Scene, index: int, resolve_effects: bool = False):
    """One body's numeric stage; with ``resolve_effects`` (one-body scenes) also the effect decisions,
    applied to the body and its invariants. Returns (part, effect report or None)."""
    from . import effects as fx
    from .effect_rules import resolve
    spec = scene.bodies[index]
    path = f"bodies[{index}]"
    body = build_body(spec, path)
    if scene.planar:
        _check_planar(body, scene)
    axes = (2,) if scene.planar else (0, 1, 2)
    if scene.jointed and spec.frame != "attached" and spec.joint is not None and spec.joint.type != "free" \
            and "root" not in body.points:
        raise SceneError(f"{path}.frame: a body on a {spec.joint.type} joint in frame {spec.frame} hangs on its "
                         f"joint by its material point 'root' (the frame's origin is elsewhere), and this "
                         f"{spec.source_type} body has none: use frame: attached, or a beam (its root is x = 0)")
    body_t, caxes, inv = _basis(body, spec.frame, axes, path)
    report, drop = None, frozenset()
    if resolve_effects:
        inv_lin = compute_invariants(body_t.without_stiffening()) if inv.second_order else inv
        report = resolve(scene, spec, body, inv, inv_lin)
        if report.dropped_modes:
            keep = [i for i in range(body.n_modes) if i not in report.dropped_modes]
            body_t, caxes, inv = _basis(fx.select_modes(body, keep), spec.frame, axes, path)
        if inv.second_order:
            inv_lin = compute_invariants(body_t.without_stiffening())
            if report.off("geometric_stiffening"):
                body_t, inv = body_t.without_stiffening(), inv_lin
            elif report.off("inertia_variation"):       # J2 holds the geometric part only
                inv = replace(inv, J2=inv.J2 - inv_lin.J2)
            elif report.off("centrifugal_softening"):   # J2 linear, J2g geometric (Structure.j2_split)
                inv = replace(inv, J2=inv_lin.J2, J2g=inv.J2 - inv_lin.J2)
        drop = report.equation_drop
    structure = Structure(inv.n_modes, spec.frame, scene.planar, zero_pattern(inv), tuple(caxes),
                          inv.second_order, drop=drop, fourth_order=inv.fourth_order)
    damping = None
    if spec.damped and inv.n_modes:
        from .model import modal_damping
        alpha, beta = spec.rayleigh
        damping = alpha * inv.Me + beta * inv.K
        if spec.damping_ratio > 0:
            damping = damping + modal_damping(inv.Me, inv.K, spec.damping_ratio)
    return BodyPart(spec, body_t, inv, structure, numeric_entries(inv), damping), report


def prepare(scene: Scene) -> Prepared:
    """Build the bodies, change to each frame's basis, compute invariants and structures."""
    tic = time.perf_counter()
    report, body_reports = None, None
    if scene.jointed:
        lists = scene.effects.mode == "list"
        done = [_prepare_body(scene, i, resolve_effects=lists) for i in range(len(scene.bodies))]
        parts = tuple(pt for pt, _ in done)
        if lists:
            from .effects import effective_jointed_scene
            reps = [rep for _, rep in done]
            n_src = [pt.invariants.n_modes + len(rep.dropped_modes) for pt, rep in done]
            scene = effective_jointed_scene(scene, reps, n_src)
            parts = tuple(replace(pt, spec=b, damping=pt.damping if b.damped else None)
                          for pt, b in zip(parts, scene.bodies))
            body_reports = {b.name: rep for b, rep in zip(scene.bodies, reps)}
    else:
        from .effects import effective_scene
        part, report = _prepare_body(scene, 0, resolve_effects=True)
        n_source = part.invariants.n_modes + len(report.dropped_modes) - len(part.structure.constraint_axes)
        eff = effective_scene(scene, report, n_source)
        if eff is not scene:   # gravity, damping or modes dropped: the model is built from the effective scene
            scene = eff
            part = replace(part, spec=scene.body, damping=part.damping if scene.body.damped else None)
        parts = (part,)
    part = parts[0]
    if scene.jointed:
        _check_jointed(scene, parts)
    else:
        _check_points(part.body, scene)
        _check_mode_counts(scene, part.invariants.n_modes - len(part.structure.constraint_axes))
        if not scene.planar and scene.motion.kind == "free":
            ev = np.linalg.eigvalsh(part.invariants.J0)
            if ev.min() <= 1e-10 * ev.max():
                raise SceneError("bodies[0]: the rigid inertia J0 is singular (a body on a line has no inertia "
                                 "about its axis), so the 3-D mass matrix is singular; use planar: true, or give "
                                 "the body rotary inertia (a beam has it by default)")
    digest = content_digest(scene, [pt.structure for pt in parts])
    return Prepared(scene, parts, digest, {"prepare_s": time.perf_counter() - tic}, report, body_reports)


def _check_jointed(scene: Scene, parts) -> None:
    by = {pt.spec.name: pt for pt in parts}
    for i, pt in enumerate(parts):
        j = pt.spec.joint
        if j.parent != "ground" and j.at not in by[j.parent].body.points:
            raise SceneError(f"bodies[{i}].joint.at: unknown point {j.at!r} of body {j.parent}; it has "
                             f"{', '.join(sorted(by[j.parent].body.points))}")
        if scene.planar and j.type == "free":
            raise SceneError(f"bodies[{i}].joint.type: a free root joint needs a 3-D scene (planar: false)")
        if scene.planar and j.type == "revolute" and abs(j.axis[2]) != 1.0:
            raise SceneError(f"bodies[{i}].joint.axis: a planar scene turns about z, got {list(j.axis)}")
        if scene.planar and j.type == "spherical":
            raise SceneError(f"bodies[{i}].joint.type: a spherical joint needs a 3-D scene (planar: false)")
        if scene.planar and j.type == "prismatic" and abs(j.axis[2]) > 0:
            raise SceneError(f"bodies[{i}].joint.axis: a planar scene slides in the xy plane, got {list(j.axis)}")
    for i, lp in enumerate(scene.loops):
        for key, body, point in (("a", lp.body_a, lp.point_a), ("b", lp.body_b, lp.point_b)):
            if body != "ground" and point not in by[body].body.points:
                raise SceneError(f"loops[{i}].{key}.point: unknown point {point!r} of body {body}; it has "
                                 f"{', '.join(sorted(by[body].body.points))}")
    for o in scene.outputs:
        for ptn in ([o.point] if o.point else []) + list(o.points):
            if ptn not in by[o.body].body.points:
                raise SceneError(f"outputs.{o.name}: unknown point {ptn!r} of body {o.body}")
    for i, ld in enumerate(scene.loads):
        if ld.point and ld.point not in by[ld.body].body.points:
            raise SceneError(f"loads[{i}].point: unknown point {ld.point!r} of body {ld.body}")
    if scene.initial.modes or scene.initial.mode_rates:
        raise SceneError("initial.modes: for jointed bodies give initial_modes / initial_mode_rates per body")


def parameter_vector(prep: Prepared, layout) -> np.ndarray:
    """The numeric parameter vector; in jointed scenes body entries are prefixed ``<body>.``."""
    from .model import parameter_value, parameter_values
    if not prep.scene.jointed:
        return parameter_values(layout, prep.entries, prep.body, prep.scene, prep.damping)
    by = {pt.spec.name: pt for pt in prep.parts}
    vals = []
    for nm in layout.p:
        head, _, rest = nm.partition(".")
        pt = by.get(head)
        vals.append(parameter_value(rest, pt.entries, pt.body, prep.scene, pt.damping) if pt else
                    parameter_value(nm, {}, None, prep.scene, None))
    return np.array(vals, dtype=float)


@dataclass(frozen=True)
class Build:
    """A compiled model in a directory, with its manifest."""

    directory: Path
    library: Path
    manifest: dict
    reused: bool
    timings: dict


def derive(prep: Prepared):
    """The sympy equations: of the body, or for jointed scenes a dict structure -> equations
    (bodies of the same structure share one derivation)."""
    from .equations import derive as _derive
    if not prep.scene.jointed:
        return _derive(prep.structure)
    out = {}
    for pt in prep.parts:
        if pt.structure not in out:
            out[pt.structure] = _derive(pt.structure)
    return out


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
    if prep.scene.jointed:
        from .assembly import BodyModel, build_multibody
        bms = [BodyModel(pt.spec, pt.body, eqs[pt.structure]) for pt in prep.parts]
        model = build_multibody(prep.model_name, prep.scene, bms)
        eqs = eqs[prep.structure]
    else:
        model = build_model(prep.model_name, eqs, prep.scene)
    timings["lower_s"] = time.perf_counter() - tic
    tic = time.perf_counter()
    say(f"generating C into {directory}")
    import casadi as ca
    manifest = {"digest": prep.digest, "symflex": __version__, "casadi": ca.__version__,
                "structure": prep.structure.key(),
                "opt_level": prep.scene.opt_level, "counts": eqs.counts, "scene": prep.scene.name}
    manifest["jacobians"] = "symbolic" if "jac_dae" in model.functions else "finite_difference"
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
    say(f"compiling ({bundle.manifest['opt_level_used']}, {bundle.manifest['c_bytes'] / 1024:.0f} kB of C)")
    compile_bundle(bundle, prep.scene.opt_level)
    timings["compile_s"] = time.perf_counter() - tic
    return Build(d, bundle.library, bundle.manifest, False, timings)
