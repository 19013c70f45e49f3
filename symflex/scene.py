"""Scene files: YAML in, a validated frozen :class:`Scene` out.

Every key, its unit and its default are documented in ``docs/scenes.md``.
Scene files are untrusted: nothing in them is evaluated; expressions go
through :mod:`symflex.expr`; files they name must lie under the scene's
directory.

The parser is split by section: :mod:`symflex.scene_types` holds the
dataclasses and keyword tables, :mod:`symflex.scene_yaml` the safe YAML
reader, :mod:`symflex.scene_bodies` the bodies, joints and loops (each body's
source block is parsed by its source module, see :mod:`symflex.bodies`) and
:mod:`symflex.scene_sections` the motion, initial state, loads, outputs,
simulation, analysis and effects. This module ties them together and
re-exports their public names.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .effects import EffectsSpec
from .expr import FUNCTIONS, Num
from .scene_bodies import check_tree, parse_body, parse_loops
from .scene_forces import check_time_only, expand_flexible, parse_forces, parse_quantities, quantity_names
from .scene_inputs import Input, parse_inputs
from .scene_sections import (parse_analysis, parse_effects_keys, parse_initial, parse_load, parse_motion,
                             parse_outputs, parse_simulation)
from .scene_types import (COMPONENTS, INTEGRATORS, JOINT_OUTPUTS, JOINTS, LOOPS, OUTPUT_KINDS, SOURCES, Analysis,
                          BodySpec, Initial, Joint, Load, Loop, Motion, Output, Scene, Simulation)
from .scene_yaml import load_yaml
from .validate import Reader, SceneError, _show

__all__ = ["SOURCES", "JOINTS", "LOOPS", "INTEGRATORS", "OUTPUT_KINDS", "JOINT_OUTPUTS", "COMPONENTS",
           "Joint", "Loop", "BodySpec", "Motion", "Initial", "Load", "Output", "Simulation", "Analysis", "Scene",
           "EffectsSpec", "Input", "SceneError", "load_scene", "parse_scene"]

_PARAM_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*", re.ASCII)
_RESERVED = ("t", "pi", "and", "or", *FUNCTIONS)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file.

    Parameters
    ----------
    path : str or Path
        The YAML file; files it names are looked up under its directory, and
        its stem is the default scene name.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        If the file cannot be read, is not UTF-8 text, or is not a valid scene.
    """
    path = Path(path)
    shown = str(path) if len(str(path)) <= 200 else f"{str(path)[:60]}... ({len(str(path))} characters)"
    try:
        if path.is_file() and path.stat().st_size > 1_000_000:
            raise SceneError(f"<scene>: file too large (> 1 MB): {shown}")
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise SceneError(f"<scene>: cannot read scene file {shown} ({e.strerror or e})") from None
    except (UnicodeDecodeError, ValueError) as e:   # ValueError: a NUL byte in the path
        where = f"byte {e.start}, got {_show(e.object[e.start:e.start + 8])}" if isinstance(
            e, UnicodeDecodeError) else str(e)
        raise SceneError(f"<scene>: {shown}: not a UTF-8 text file ({where})") from None
    return parse_scene(text, path.parent, default_name=path.stem)


def _parameters(r: Reader) -> dict:
    """``parameters``: identifier -> number (not t, pi, and, or or a function name)."""
    pr = r.sub("parameters", {})
    params = {}
    for k in list(pr.data):
        if not (isinstance(k, str) and _PARAM_NAME.fullmatch(k) and k not in _RESERVED):
            raise SceneError(f"parameters.{k}: parameter names must be identifiers (ASCII letters, digits, _; "
                             f"starting with a letter) other than t, pi, and, or and the function names, got {k!r}")
        params[k] = pr.number(k)
    return params


def _check_motion(motion: Motion, bodies) -> None:
    """A prescribed motion moves the first body's attached frame; jointed scenes move through their joints."""
    if motion.kind == "prescribed" and bodies[0].frame != "attached":
        raise SceneError(f"bodies[0].frame: a prescribed motion moves the frame the body is attached to, so it "
                         f"needs frame: attached (another frame would move a different point), got {bodies[0].frame}")
    if bodies[0].joint is not None and motion.kind != "free":
        raise SceneError("motion: a scene of jointed bodies moves through its joints; remove motion "
                         "(or use type: free)")


def _check_planar(data: dict, gravity: tuple, motion: Motion, loads: tuple) -> None:
    """A planar scene: gravity, the prescribed motion and the loads stay in the xy plane."""
    if abs(gravity[2]) > 0:
        raise SceneError(f"gravity: a planar scene needs gravity in the xy plane, got {list(gravity)}")
    if motion.kind == "prescribed" and abs(motion.axis[2]) != 1.0:
        raise SceneError(f"motion.axis: a planar scene rotates about z, got {list(motion.axis)}")
    if motion.kind == "prescribed" and motion.position[2] != Num(0.0):
        raise SceneError(f"motion.position[2]: a planar scene moves in the xy plane, so this must be 0, got "
                         f"{_show(data['motion']['position'][2])}")
    for i, ld in enumerate(loads):
        for j in ((2,) if ld.kind == "force" else (0, 1)):
            if ld.value[j] != Num(0.0):
                raise SceneError(f"loads[{i}].value[{j}]: a planar scene takes in-plane forces and z torques "
                                 f"only, so this component must be 0, got {_show(data['loads'][i]['value'][j])}")


def _check_rigid(bodies, planar: bool) -> None:
    """Rigid bodies: in a planar scene every point lies in the xy plane and only Izz acts (so only Izz may
    be given); in 3-D the principal moments satisfy the triangle inequality (I_a <= I_b + I_c)."""
    for i, b in enumerate(bodies):
        if b.source_type != "rigid":
            continue
        key, src = f"bodies[{i}].rigid", b.source
        I = np.asarray(src["inertia"], dtype=float)
        if planar:
            pts = [("com", src["com"])] + [(f"points.{k}", v) for k, v in src["points"].items()]
            for name, v in pts:
                if v[2] != 0:
                    raise SceneError(f"{key}.{name}[2]: a planar scene keeps its bodies in the xy plane, so this "
                                     f"must be 0, got {v[2]:g}")
            off = [(a, c) for a in range(3) for c in range(3) if (a, c) != (2, 2) and I[a, c] != 0]
            if off:
                a, c = off[0]
                raise SceneError(f"{key}.inertia: a planar scene turns its bodies about z only, so only Izz acts; "
                                 f"give [0, 0, Izz] (entry [{a}][{c}] is {I[a, c]:g}, which would not be used "
                                 "consistently)")
            continue
        if np.abs(I - I.T).max() > 1e-12 * max(np.abs(I).max(), 1e-300):
            raise SceneError(f"{key}.inertia: must be symmetric, got {I.tolist()}")
        ev = np.linalg.eigvalsh(0.5 * (I + I.T))
        tol = 1e-9 * max(ev.max(), 0.0)
        if ev.min() < -tol:
            raise SceneError(f"{key}.inertia: must be positive semi-definite, got principal moments {ev.tolist()}")
        if ev[2] > ev[0] + ev[1] + tol:
            raise SceneError(f"{key}.inertia: the principal moments must satisfy the triangle inequality "
                             f"(each at most the sum of the other two, as for any mass distribution), got "
                             f"{[float(f'{e:.6g}') for e in ev]}")


def parse_scene(text: str, directory: str | Path = ".", default_name: str = "scene") -> Scene:
    """Validate scene YAML ``text``; files it names are looked up under ``directory``.

    Parameters
    ----------
    text : str
        The scene file's text (at most 1 MB).
    directory : str or Path
        The scene's directory.
    default_name : str
        The scene name if the text gives none (used if it is an identifier, else ``scene``).

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        Naming the first offending key path, its value and what is expected.
    """
    if len(text) > 1_000_000:
        raise SceneError("<scene>: file too large (> 1 MB)")
    data = load_yaml(text)
    directory = Path(directory)
    r = Reader(data, "")
    name = r.string("name", default_name if default_name.isidentifier() else "scene", identifier=True)
    params = _parameters(r)
    inputs = parse_inputs(r.sub("inputs", {}), _RESERVED, params)
    names = tuple(params) + tuple(i.name for i in inputs)     # what drives, motions and loads may use
    qnames = quantity_names(r, names + _RESERVED)             # what force drives, loads and force laws may add

    bodies = tuple(parse_body(b, directory, names + qnames, qnames) for b in r.items("bodies"))
    check_tree(bodies)
    check_time_only(bodies, qnames)
    bodies, transmissions = expand_flexible(bodies)
    check_tree(bodies)
    planar = r.boolean("planar", False)
    motion = parse_motion(r.sub("motion", {"type": "free"}), names)
    _check_motion(motion, bodies)
    initial = parse_initial(r.sub("initial", {}), planar)
    gravity = tuple(r.vector("gravity", [0.0, 0.0, 0.0]))
    body_names = [b.name for b in bodies]
    loads = tuple(parse_load(x, names + qnames, body_names) for x in r.items("loads", []))
    quantities = parse_quantities(r.sub("quantities", {}), bodies)
    forces = transmissions + parse_forces(r.items("forces", []), bodies, names, qnames)
    if (forces or quantities) and not bodies[0].joint:
        raise SceneError(f"{'forces' if forces else 'quantities'}: force elements and quantities of the motion "
                         "need a scene of jointed bodies (bodies[i].joint)")
    loops = parse_loops(r.items("loops", []), bodies, planar)
    stab = r.number("loop_stabilization", 20.0, min=0)
    outputs = parse_outputs(r.sub("outputs", {}), motion, bodies, loops, forces)
    simulation = parse_simulation(r.sub("simulation", {}))
    analysis = parse_analysis(r.sub("analysis", {}), params)
    bopt = r.sub("build", {})
    opt = bopt.string("optimization", "auto", choices=("auto", "-O0", "-Og", "-O1", "-O2", "-O3"))
    jac = bopt.string("jacobian", "auto", choices=("auto", "symbolic", "finite_difference"))
    if simulation.integrator == "idas_c":       # the generated C driver integrates with the analytic Jacobian only
        if jac == "finite_difference":
            raise bopt.error("jacobian", "simulation.integrator idas_c needs the analytic Jacobian: symbolic or "
                                         "auto, got 'finite_difference'")
        jac = "symbolic"
    assembly = bopt.string("assembly", "auto", choices=("auto", "inline", "composed"))
    effects = parse_effects_keys(r, bodies, directory)
    r.finish()
    if planar:
        _check_planar(data, gravity, motion, loads)
    _check_rigid(bodies, planar)
    return Scene(name, directory, params, bodies, planar, motion, initial, gravity, loads, outputs, simulation,
                 opt_level=opt, analysis=analysis, jacobian=jac, assembly=assembly, loops=loops,
                 loop_stabilization=stab, effects=effects, inputs=inputs, forces=forces, quantities=quantities,
                 text=text)
