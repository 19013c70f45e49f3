"""Scene files: YAML in, a validated frozen :class:`Scene` out.

Every key, its unit and its default are documented in ``docs/scenes.md``.
Scene files are untrusted: nothing in them is evaluated; expressions go
through :mod:`symflex.expr`; files they name must lie under the scene's
directory.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .effects import EffectsSpec, parse_effects
from .expr import FUNCTIONS, Num
from .frames import FRAMES
from .validate import Reader, SceneError, _show, check_number, check_seq

SOURCES = ("beam", "lumped", "fe", "rigid")
JOINTS = ("revolute", "prismatic", "spherical", "fixed", "free")
LOOPS = ("revolute", "spherical")
INTEGRATORS = ("idas", "cvodes", "adams", "rk")  # adams: CVODES with Adams-Moulton
OUTPUT_KINDS = {
    # kind: (needs component, needs point, needs points, needs mode)
    "energy": (False, False, False, False),
    "kinetic_energy": (False, False, False, False),
    "strain_energy": (False, False, False, False),
    "angular_velocity": (True, False, False, False),
    "linear_momentum": (True, False, False, False),
    "angular_momentum": (True, False, False, False),
    "deflection": (True, True, False, False),
    "position": (True, True, False, False),
    "elongation": (False, False, True, False),
    "chord_deflection": (True, True, True, False),
    "modal": (False, False, False, True),
    "reaction_force": (True, False, False, False),
    "reaction_torque": (True, False, False, False),
    "constraint_residual": (False, False, False, False),
    "quaternion_drift": (False, False, False, False),
    "joint_coordinate": (False, False, False, False),
    "joint_rate": (False, False, False, False),
    "joint_reaction": (False, False, False, False),
    "constraint_drift": (False, False, False, False),
}
JOINT_OUTPUTS = ("joint_coordinate", "joint_rate", "joint_reaction")
COMPONENTS = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Joint:
    """How a body hangs on its parent (``ground`` or an earlier body).

    The child's frame origin sits at material point ``at`` of the parent (or at
    the inertial position ``at`` on the ground) and moves with the parent's
    deformation: translation and small rotation from the mode shapes there.
    ``axis`` (parent-frame components) is the rotation axis of a revolute and
    the sliding direction of a prismatic joint. ``drive``: free, ``force``
    (a force/torque expression ``value`` on the joint coordinate) or
    ``prescribed`` (the coordinate is the expression ``value`` of t).
    """

    type: str
    parent: str
    at: object              # point name (body parent) or 3-vector (ground)
    axis: tuple = (0.0, 0.0, 1.0)
    quaternion: tuple = (1.0, 0.0, 0.0, 0.0)   # child orientation at q = 0, relative to the joint frame
    drive: str = "free"
    value: object = None
    q0: float = 0.0
    u0: float = 0.0
    omega0: tuple = (0.0, 0.0, 0.0)  # spherical: initial relative angular velocity (child components)
    hold: bool = False               # keep q0, u0 when the initial state is fitted to loop constraints


@dataclass(frozen=True)
class Loop:
    """A loop-closure joint between material point ``point_a`` of ``body_a`` and ``point_b`` of ``body_b``
    (``ground``: ``point_b`` is an inertial position). ``spherical``: the points coincide; ``revolute``:
    they coincide and, in 3-D, the body-frame ``axis`` of each stays aligned."""

    name: str
    type: str
    body_a: str
    point_a: str
    body_b: str
    point_b: object        # point name, or 3-vector on the ground
    axis_a: tuple = (0.0, 0.0, 1.0)
    axis_b: tuple = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class BodySpec:
    """One body: its source (validated keyword arguments), frame choice, damping and joint."""

    name: str
    source_type: str
    source: dict
    frame: str
    damping_ratio: float = 0.0
    joint: Joint | None = None
    initial_modes: tuple = ()
    initial_mode_rates: tuple = ()
    rayleigh: tuple = (0.0, 0.0)   # (alpha 1/s, beta s): C = alpha Me + beta K in modal coordinates

    @property
    def damped(self) -> bool:
        return self.damping_ratio > 0 or any(c > 0 for c in self.rayleigh)


@dataclass(frozen=True)
class Motion:
    """How the body frame moves: ``free`` or ``prescribed`` (position(t), rotation angle(t) about a fixed axis)."""

    kind: str
    position: tuple = ()
    axis: tuple = (0.0, 0.0, 1.0)
    angle: Any = None


@dataclass(frozen=True)
class Initial:
    """Initial state. velocity: inertial components of the origin velocity; angular_velocity: body components."""

    position: tuple = (0.0, 0.0, 0.0)
    quaternion: tuple = (1.0, 0.0, 0.0, 0.0)
    velocity: tuple = (0.0, 0.0, 0.0)
    angular_velocity: tuple = (0.0, 0.0, 0.0)
    modes: tuple = ()
    mode_rates: tuple = ()


@dataclass(frozen=True)
class Load:
    kind: str            # force | torque
    body: str            # the body it acts on
    point: str | None    # material point for forces (None: frame origin)
    frame: str           # body | inertial
    value: tuple         # three expressions of t


@dataclass(frozen=True)
class Output:
    name: str
    kind: str
    body: str = ""
    component: int | None = None
    point: str | None = None
    points: tuple = ()
    mode: int | None = None


@dataclass(frozen=True)
class Simulation:
    t_end: float = 1.0
    n_output: int = 201
    integrator: str = "idas"
    rtol: float = 1e-8
    atol: float = 1e-10
    rk_steps: int = 10
    max_num_steps: int = 100000


@dataclass(frozen=True)
class Analysis:
    """``symflex modes``: linearize at ``time``; optionally sweep a parameter (a Campbell diagram)."""

    time: float | None = None          # default: simulation.t_end
    n_frequencies: int = 6
    sweep_parameter: str | None = None
    sweep_values: tuple = ()
    frequency_scale: float | None = None  # report omega * scale (dimensionless) instead of Hz


@dataclass(frozen=True)
class Scene:
    """A validated scene (see docs/scenes.md)."""

    name: str
    directory: Path
    parameters: dict
    bodies: tuple
    planar: bool
    motion: Motion
    initial: Initial
    gravity: tuple
    loads: tuple
    outputs: tuple
    simulation: Simulation
    opt_level: str = "auto"
    analysis: Analysis = Analysis()
    jacobian: str = "auto"
    assembly: str = "auto"               # jointed scenes: inline (one SX graph), composed (MX of SX functions)
    loops: tuple = ()
    loop_stabilization: float = 20.0     # 1/s: Baumgarte, phi'' + 2a phi' + a^2 phi = 0
    effects: EffectsSpec = EffectsSpec()
    text: str = field(default="", repr=False)

    @property
    def body(self) -> BodySpec:
        return self.bodies[0]

    @property
    def jointed(self) -> bool:
        """Bodies joined by joints (a multibody scene) rather than one body with a frame motion."""
        return self.bodies[0].joint is not None

    def body_named(self, name: str) -> BodySpec:
        return next(b for b in self.bodies if b.name == name)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise SceneError(f"{path}: cannot read scene file ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise SceneError(f"{path}: not a UTF-8 text file (byte {e.start}), "
                         f"got {_show(e.object[e.start:e.start + 8])}") from None
    return parse_scene(text, path.parent, default_name=path.stem)


class _SafeLoader(yaml.SafeLoader):
    """SafeLoader without YAML's implicit timestamps (2020-01-01 stays a string)."""


_SafeLoader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:timestamp"]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_MERGE_TAG = "tag:yaml.org,2002:merge"


def _key_path(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


def _check_keys(loader: _SafeLoader, root) -> None:
    """Duplicate keys, merge keys (<<) and non-scalar keys are errors naming the key path."""
    stack, done = [(root, "")], set()
    while stack:
        node, path = stack.pop()
        if id(node) in done:  # an alias of a node already checked
            continue
        done.add(id(node))
        if isinstance(node, yaml.SequenceNode):
            stack.extend((v, f"{path}[{i}]") for i, v in enumerate(node.value))
        elif isinstance(node, yaml.MappingNode):
            first = {}
            for k, v in node.value:
                line = k.start_mark.line + 1
                if k.tag == _MERGE_TAG:
                    raise SceneError(f"{path or '<scene>'}: YAML merge keys are not supported (line {line}), got '<<'")
                if not isinstance(k, yaml.ScalarNode):
                    raise SceneError(f"{path or '<scene>'}: keys must be plain names (line {line}), got a "
                                     f"{'list' if isinstance(k, yaml.SequenceNode) else 'mapping'} as a key")
                key = loader.construct_object(k)
                if key in first:
                    lines = f"line {line}" if first[key] == line else f"lines {first[key]} and {line}"
                    raise SceneError(f"{_key_path(path, key)}: duplicate key ({lines}), got {key!r} twice")
                first[key] = line
                stack.append((v, _key_path(path, key)))


def _load_yaml(text: str):
    loader = _SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_keys(loader, node)
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        what = "; ".join(m for m in (getattr(e, "context", None), getattr(e, "problem", None)) if m) or str(e)
        where, got = "", ""
        if mark is not None:
            where = f" at line {mark.line + 1}, column {mark.column + 1}"
            lines = text.splitlines()
            if mark.line < len(lines):
                got = f", got {_show(lines[mark.line].strip())}"
        raise SceneError(f"<scene>: not valid YAML{where}: {' '.join(what.split())}{got}") from None
    except RecursionError:
        raise SceneError("<scene>: not valid YAML: nested too deeply") from None
    finally:
        loader.dispose()


_PARAM_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*", re.ASCII)
_RESERVED = ("t", "pi", "and", "or", *FUNCTIONS)


def parse_scene(text: str, directory: str | Path = ".", default_name: str = "scene") -> Scene:
    """Validate scene YAML ``text``; files it names are looked up under ``directory``."""
    if len(text) > 1_000_000:
        raise SceneError("<scene>: file too large (> 1 MB)")
    data = _load_yaml(text)
    directory = Path(directory)
    r = Reader(data, "")
    name = r.string("name", default_name if default_name.isidentifier() else "scene", identifier=True)
    pr = r.sub("parameters", {})
    params = {}
    for k in list(pr.data):
        if not (isinstance(k, str) and _PARAM_NAME.fullmatch(k) and k not in _RESERVED):
            raise SceneError(f"parameters.{k}: parameter names must be identifiers (ASCII letters, digits, _; "
                             f"starting with a letter) other than t, pi, and, or and the function names, got {k!r}")
        params[k] = pr.number(k)
    names = tuple(params)

    bodies = tuple(_body(b, directory, names) for b in r.items("bodies"))
    _check_tree(bodies)
    planar = r.boolean("planar", False)
    motion = _motion(r.sub("motion", {"type": "free"}), names)
    if motion.kind == "prescribed" and bodies[0].frame != "attached":
        raise SceneError(f"bodies[0].frame: a prescribed motion moves the frame the body is attached to, so it "
                         f"needs frame: attached (another frame would move a different point), got {bodies[0].frame}")
    if bodies[0].joint is not None and motion.kind != "free":
        raise SceneError("motion: a scene of jointed bodies moves through its joints; remove motion "
                         "(or use type: free)")
    initial = _initial(r.sub("initial", {}), planar)
    gravity = tuple(r.vector("gravity", [0.0, 0.0, 0.0]))
    body_names = [b.name for b in bodies]
    loads = tuple(_load(x, names, body_names) for x in r.items("loads", []))
    loops = tuple(_loop(x, bodies, planar) for x in r.items("loops", []))
    if loops and not bodies[0].joint:
        raise SceneError("loops: loop-closure joints need a scene of jointed bodies (bodies[i].joint)")
    seen = set()
    for i, lp in enumerate(loops):
        if lp.name in seen:
            raise SceneError(f"loops[{i}].name: must be unique, got {lp.name!r} twice")
        seen.add(lp.name)
    stab = r.number("loop_stabilization", 20.0, min=0)
    outputs = _outputs(r.sub("outputs", {}), motion, bodies, loops)
    simulation = _simulation(r.sub("simulation", {}))
    analysis = _analysis(r.sub("analysis", {}), params)
    bopt = r.sub("build", {})
    opt = bopt.string("optimization", "auto", choices=("auto", "-O0", "-O1", "-O2", "-O3"))
    jac = bopt.string("jacobian", "auto", choices=("auto", "symbolic", "finite_difference"))
    assembly = bopt.string("assembly", "auto", choices=("auto", "inline", "composed"))
    effects = _effects(r, bodies)
    r.finish()
    if planar:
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
    return Scene(name, directory, params, bodies, planar, motion, initial, gravity, loads, outputs, simulation,
                 opt_level=opt, analysis=analysis, jacobian=jac, assembly=assembly, loops=loops,
                 loop_stabilization=stab, effects=effects, text=text)


def _effects(r: Reader, bodies) -> EffectsSpec:
    """``effects`` (all, auto or a list of effect names) and ``effects_tolerance`` (docs/effects.md)."""
    spec = parse_effects(r.raw("effects", "all"), r.number("effects_tolerance", None, min_exclusive=0, max=1))
    if spec.mode == "auto" and bodies[0].joint is not None:
        raise SceneError("effects: auto needs a one-body scene (its estimates use the frame motion); jointed "
                         "scenes take all or a list, applied to every body, got auto")
    return spec


def _check_tree(bodies) -> None:
    names = [b.name for b in bodies]
    if len(set(names)) != len(names):
        raise SceneError(f"bodies: body names must be unique, got {names}")
    jointed = [b.joint is not None for b in bodies]
    if len(bodies) > 1 and not all(jointed):
        i = jointed.index(False)
        raise SceneError(f"bodies[{i}].joint: missing; a scene of several bodies joins every body by a joint")
    seen = []
    for i, b in enumerate(bodies):
        j = b.joint
        if j is None:
            continue
        if j.parent != "ground" and j.parent not in seen:
            raise SceneError(f"bodies[{i}].joint.parent: must be ground or an earlier body "
                             f"({', '.join(seen) or 'none yet'}), got {j.parent!r}")
        if j.type == "free" and j.parent != "ground":
            raise SceneError(f"bodies[{i}].joint.type: a free joint must connect to the ground, got parent {j.parent!r}")
        if j.type == "free" and i > 0:
            raise SceneError(f"bodies[{i}].joint.type: only the first body may have a free joint, got free")
        seen.append(b.name)


def _joint(r: Reader, names) -> Joint:
    kind = r.string("type", choices=JOINTS)
    parent = r.string("parent", "ground")
    if parent == "ground":
        at = tuple(r.vector("at", [0.0, 0.0, 0.0]))
    else:
        at = r.string("at")
    axis = r.vector("axis", [0.0, 0.0, 1.0])
    na = math.sqrt(sum(a * a for a in axis))
    if na == 0:
        raise r.error("axis", f"must be a nonzero vector, got {axis}")
    q = r.vector("quaternion", [1.0, 0.0, 0.0, 0.0], length=4)
    nq = math.sqrt(sum(a * a for a in q))
    if abs(nq - 1) > 1e-6:
        raise r.error("quaternion", f"must be a unit quaternion [w, x, y, z], got norm {nq:.6g}")
    drive = r.string("drive", "free", choices=("free", "force", "prescribed"))
    if kind in ("fixed", "free") and drive != "free":
        raise r.error("drive", f"a {kind} joint has no coordinate to drive, got {drive}")
    if kind == "spherical" and drive == "prescribed":
        raise r.error("drive", "a spherical joint is free or driven by a torque (drive: force), got prescribed")
    if kind == "spherical" and drive == "force":   # a torque vector, components in the joint's rotating frame
        value = tuple(_expr_item(r, "value", i, v, names) for i, v in enumerate(r.seq("value", length=3)))
    else:
        value = r.expression("value", names) if drive != "free" else None
    q0, u0 = (r.number("q0", 0.0), r.number("u0", 0.0)) if kind in ("revolute", "prismatic") else (0.0, 0.0)
    omega0 = tuple(r.vector("omega0", [0.0, 0.0, 0.0])) if kind == "spherical" else (0.0, 0.0, 0.0)
    hold = r.boolean("hold", False) if kind in ("revolute", "prismatic", "spherical") else False
    return Joint(kind, parent, at, tuple(a / na for a in axis), tuple(a / nq for a in q), drive, value,
                 q0, u0, omega0, hold)


def _body(r: Reader, directory: Path, names=()) -> BodySpec:
    name = r.string("name", "body", identifier=True)
    present = [s for s in SOURCES if r.has(s)]
    if len(present) != 1:
        raise SceneError(f"{r.path}: must have exactly one source key among {', '.join(SOURCES)}, got "
                         f"{', '.join(present) or 'none'}")
    kind = present[0]
    s = r.sub(kind)
    if kind == "beam":
        I = s.number("I", None, min_exclusive=0)
        Iy = s.number("Iy", I, min_exclusive=0)
        if Iy is None:
            raise s.error("I", "missing (give I, or Iy and optionally Iz)")
        src = dict(length=s.number("length", min_exclusive=0), E=s.number("E", min_exclusive=0),
                   rho=s.number("rho", min_exclusive=0), A=s.number("A", min_exclusive=0), Iy=Iy,
                   Iz=s.number("Iz", Iy, min_exclusive=0),
                   ends=s.string("ends", "free-free", choices=("clamped-free", "free-free", "pinned-free")),
                   planes=tuple(_planes(s)), n_modes=s.number("modes", 4, min=0, max=40, integer=True),
                   axial_modes=s.number("axial_modes", 0, min=0, max=20, integer=True),
                   geometric_stiffening=s.boolean("geometric_stiffening", False),
                   tip_mass=s.number("tip_mass", 0.0, min=0), tip_inertia=s.number("tip_inertia", 0.0, min=0))
        if src["geometric_stiffening"] and src["ends"] == "free-free":
            raise s.error("geometric_stiffening", "needs ends clamped-free or pinned-free (a root that does not "
                                                   "move axially), got ends free-free")
        order = s.number("stiffening_order", 2, integer=True)
        if order not in (2, 4):
            raise s.error("stiffening_order", f"must be 2 or 4, got {order!r}")
        if order == 4 and not src["geometric_stiffening"]:
            raise s.error("stiffening_order", "4 needs geometric_stiffening: true")
        if order == 4 and (len(src["planes"]) != 1 or src["axial_modes"]):
            raise s.error("stiffening_order", f"4 is derived for inextensible bending in one plane: needs one entry "
                                              f"in planes and axial_modes 0, got planes {list(src['planes'])} and "
                                              f"axial_modes {src['axial_modes']}")
        if order == 4:
            src["stiffening_order"] = order
        if s.has("spin"):
            spin = s.seq("spin", length=3)
            src["spin"] = tuple(check_number(x, f"{s.path}.spin[{i}]") for i, x in enumerate(spin))
            if src["axial_modes"] and any(src["spin"]):
                raise s.error("spin", "modes at a spin rate are not available together with axial_modes")
        pts = s.sub("points", {})
        src["points"] = {k: pts.number(k, min=0, max=src["length"]) for k in list(pts.data)}
        for k in src["points"]:
            if not (isinstance(k, str) and k.isidentifier()):
                raise SceneError(f"{pts.path}.{k}: point names must be identifiers, got {k!r}")
    elif kind == "lumped":
        masses = [check_number(m, f"{s.path}.masses[{i}]", min_exclusive=0)
                  for i, m in enumerate(s.seq("masses", min_length=2))]
        pos = s.seq("positions", length=len(masses))
        positions = []
        for i, p in enumerate(pos):
            p = check_seq(p, f"{s.path}.positions[{i}]")
            if len(p) not in (2, 3):
                raise SceneError(f"{s.path}.positions[{i}]: must have 2 or 3 coordinates, got {len(p)}")
            positions.append([check_number(x, f"{s.path}.positions[{i}][{j}]") for j, x in enumerate(p)] + [0.0] * (3 - len(p)))
        node_names = s.seq("names", [f"p{i}" for i in range(len(masses))], length=len(masses))
        for i, nm in enumerate(node_names):
            if not (isinstance(nm, str) and nm.isidentifier()):
                raise SceneError(f"{s.path}.names[{i}]: must be an identifier, got {nm!r}")
        springs = []
        for i, sp_ in enumerate(s.seq("springs", min_length=1)):
            sp_ = check_seq(sp_, f"{s.path}.springs[{i}]", length=3)
            ends = []
            for j in range(2):
                e = sp_[j]
                if isinstance(e, str) and e in node_names:
                    e = node_names.index(e)
                e = check_number(e, f"{s.path}.springs[{i}][{j}]", min=0, max=len(masses) - 1, integer=True)
                ends.append(e)
            springs.append((ends[0], ends[1], check_number(sp_[2], f"{s.path}.springs[{i}][2]", min_exclusive=0)))
        cl = s.sub("clamps", {})
        clamps = {}
        for k in list(cl.data):
            if k not in node_names:
                raise SceneError(f"{cl.path}.{k}: unknown node; expected one of {', '.join(node_names)}")
            d = cl.string(k)
            if not d or any(c not in "xyz" for c in d):
                raise SceneError(f"{cl.path}.{k}: must be a string of directions from 'xyz', got {d!r}")
            clamps[k] = list(d)
        src = dict(masses=masses, positions=positions, springs=springs, node_names=list(node_names),
                   clamps=clamps or None, n_modes=s.number("modes", None, min=1, integer=True))
    elif kind == "rigid":
        com = s.vector("com", [0.0, 0.0, 0.0])
        inertia = s.raw("inertia", [0.0, 0.0, 0.0])
        inertia = check_seq(inertia, f"{s.path}.inertia")
        if len(inertia) == 3 and all(not isinstance(v, (list, tuple)) for v in inertia):
            I = [[check_number(inertia[a], f"{s.path}.inertia[{a}]", min=0) if a == b else 0.0 for b in range(3)]
                 for a in range(3)]
        elif len(inertia) == 3:
            I = [[check_number(v, f"{s.path}.inertia[{a}][{b}]") for b, v in
                  enumerate(check_seq(row, f"{s.path}.inertia[{a}]", length=3))] for a, row in enumerate(inertia)]
        else:
            raise s.error("inertia", f"must be 3 principal moments or a 3x3 matrix, got {len(inertia)} entries")
        pts = s.sub("points", {})
        src = dict(mass=s.number("mass", min_exclusive=0), com=com, inertia=I,
                   points={k: pts.vector(k) for k in list(pts.data)})
        for k in src["points"]:
            if not (isinstance(k, str) and k.isidentifier()):
                raise SceneError(f"{pts.path}.{k}: point names must be identifiers")
    else:
        src = dict(n_modes=s.number("modes", min=1, max=200, integer=True),
                   clamped_nodes=tuple(check_number(v, f"{s.path}.clamped_nodes[{i}]", min=0, integer=True)
                                       for i, v in enumerate(s.seq("clamped_nodes", []))),
                   dofs=s.string("dofs", None) if s.has("dofs") else None)
        for key in ("file", "mass", "stiffness", "nodes"):
            if s.has(key):
                src[key] = _scene_file(s, key, directory)
        given = [k for k in ("mass", "stiffness", "nodes") if k in src]
        if "file" in src and given:
            raise SceneError(f"{s.path}: give file (an .npz), or mass, stiffness and nodes files, not both, "
                             f"got file and {', '.join(given)}")
        if "file" not in src and len(given) != 3:
            raise SceneError(f"{s.path}: give file (an .npz), or mass, stiffness and nodes files, got "
                             f"{', '.join(given) or 'none of them'}")
        pts = s.sub("points", {})
        src["points"] = {k: pts.number(k, min=0, integer=True) for k in list(pts.data)}
        for k in src["points"]:
            if not (isinstance(k, str) and k.isidentifier()):
                raise SceneError(f"{pts.path}.{k}: point names must be identifiers, got {k!r}")
    frame = r.string("frame", "attached", choices=FRAMES)
    damping = r.number("damping_ratio", 0.0, min=0, max=10)
    rayleigh = tuple(r.vector("rayleigh", [0.0, 0.0], length=2))
    for i, c in enumerate(rayleigh):
        if c < 0:
            raise SceneError(f"{r.path}.rayleigh[{i}]: must be >= 0 ([alpha 1/s, beta s]), got {c}")
    if frame == "free_modes" and (kind == "beam" and src["ends"] != "free-free"
                                  or kind == "lumped" and src["clamps"] or kind == "fe" and src["clamped_nodes"]):
        raise SceneError(f"{r.path}.frame: free_modes needs a free body (beam ends free-free, no clamps), got "
                         f"frame free_modes with a constrained source")
    joint = _joint(r.sub("joint"), names) if r.has("joint") else None
    modes0 = tuple(check_number(x, f"{r.path}.initial_modes[{i}]") for i, x in enumerate(r.seq("initial_modes", [])))
    rates0 = tuple(check_number(x, f"{r.path}.initial_mode_rates[{i}]")
                   for i, x in enumerate(r.seq("initial_mode_rates", [])))
    return BodySpec(name, kind, src, frame, damping, joint, modes0, rates0, rayleigh)


def _planes(s: Reader) -> list[str]:
    v = s.raw("planes", ["y"])
    v = [v] if isinstance(v, str) else check_seq(v, f"{s.path}.planes", min_length=1)
    for i, p in enumerate(v):
        if p not in ("y", "z"):
            raise SceneError(f"{s.path}.planes[{i}]: must be 'y' or 'z', got {p!r}")
    if len(set(v)) != len(v):
        raise SceneError(f"{s.path}.planes: repeated entries {v}")
    return list(v)


def _scene_file(s: Reader, key: str, directory: Path) -> Path:
    rel = s.string(key)
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts:
        raise s.error(key, f"must be a path relative to the scene's directory without '..', got {rel!r}")
    full = directory / p
    if not full.is_file():
        raise s.error(key, f"file not found: {rel!r} (relative to {directory})")
    if not full.resolve().is_relative_to(directory.resolve()):
        raise s.error(key, f"must lie under the scene's directory (a symbolic link leads outside), got {rel!r}")
    return full


def _motion(r: Reader, names) -> Motion:
    kind = r.string("type", "free", choices=("free", "prescribed"))
    if kind == "free":
        return Motion("free")
    pos = r.seq("position", [0, 0, 0], length=3)
    position = tuple(_expr_item(r, "position", i, v, names) for i, v in enumerate(pos))
    axis = r.vector("axis", [0.0, 0.0, 1.0])
    nrm = math.sqrt(sum(a * a for a in axis))
    if nrm == 0:
        raise r.error("axis", f"must be a nonzero vector, got {axis}")
    angle = r.expression("angle", names, 0)
    return Motion("prescribed", position, tuple(a / nrm for a in axis), angle)


def _expr_item(r: Reader, key, i, v, names):
    from .validate import check_expression
    return check_expression(v, f"{r.path}.{key}[{i}]", names)


def _initial(r: Reader, planar: bool) -> Initial:
    pos = tuple(r.vector("position", [0.0, 0.0, 0.0]))
    if r.has("quaternion"):
        q = r.vector("quaternion", length=4)
        nq = math.sqrt(sum(a * a for a in q))
        if abs(nq - 1) > 1e-6:
            raise r.error("quaternion", f"must be a unit quaternion [w, x, y, z], got norm {nq:.6g}")
        quat = tuple(a / nq for a in q)
    else:
        o = r.sub("orientation", {})
        axis = o.vector("axis", [0.0, 0.0, 1.0])
        na = math.sqrt(sum(a * a for a in axis))
        if na == 0:
            raise o.error("axis", f"must be a nonzero vector, got {axis}")
        ang = o.number("angle", 0.0)
        quat = (math.cos(ang / 2),) + tuple(math.sin(ang / 2) * a / na for a in axis)
    vel = tuple(r.vector("velocity", [0.0, 0.0, 0.0]))
    om = tuple(r.vector("angular_velocity", [0.0, 0.0, 0.0]))
    modes = tuple(check_number(x, f"{r.path}.modes[{i}]") for i, x in enumerate(r.seq("modes", [])))
    rates = tuple(check_number(x, f"{r.path}.mode_rates[{i}]") for i, x in enumerate(r.seq("mode_rates", [])))
    if planar:
        if pos[2] != 0 or vel[2] != 0 or om[0] != 0 or om[1] != 0 or quat[1] != 0 or quat[2] != 0:
            raise SceneError(f"{r.path or 'initial'}: a planar scene needs z = 0, v_z = 0, rotation about z only")
    return Initial(pos, quat, vel, om, modes, rates)


def _load(r: Reader, names, bodies) -> Load:
    kind = r.string("type", choices=("force", "torque"))
    body = r.string("body", bodies[0], choices=bodies)
    point = r.string("point", None) if kind == "force" and r.has("point") else None
    frame = r.string("frame", "body", choices=("body", "inertial"))
    vals = r.seq("value", length=3)
    return Load(kind, body, point, frame, tuple(_expr_item(r, "value", i, v, names) for i, v in enumerate(vals)))


def _loop(r: Reader, bodies, planar: bool) -> Loop:
    names = [b.name for b in bodies]
    name = r.string("name", identifier=True)
    kind = r.string("type", choices=LOOPS)
    ends = []
    for key in ("a", "b"):
        e = r.sub(key)
        body = e.string("body", choices=tuple(names) + (("ground",) if key == "b" else ()))
        point = tuple(e.vector("point")) if body == "ground" else e.string("point")
        axis = e.vector("axis", [0.0, 0.0, 1.0])
        na = math.sqrt(sum(a * a for a in axis))
        if na == 0:
            raise e.error("axis", f"must be a nonzero vector, got {axis}")
        if planar and any(abs(a) > 0 for a in axis[:2]):
            raise e.error("axis", f"a planar scene's joints turn about z, got {axis}")
        e.finish()
        ends.append((body, point, tuple(a / na for a in axis)))
    if ends[0][0] == ends[1][0]:
        raise r.error("b.body", f"must differ from a.body, got {ends[1][0]!r} for both")
    return Loop(name, kind, ends[0][0], ends[0][1], ends[1][0], ends[1][1], ends[0][2], ends[1][2])


def _outputs(r: Reader, motion: Motion, bodies, loops=()) -> tuple:
    out = []
    names = [b.name for b in bodies]
    for name in list(r.data):
        if not (isinstance(name, str) and name.isidentifier() and name != "t"):
            raise SceneError(f"outputs.{name}: output names must be identifiers other than t")
        o = r.sub(name)
        kind = o.string("kind", choices=tuple(OUTPUT_KINDS))
        bname = o.string("body", names[0], choices=names)
        body = bodies[names.index(bname)]
        if kind in JOINT_OUTPUTS:
            if body.joint is None or body.joint.type in ("fixed", "free", "spherical"):
                raise o.error("kind", f"{kind} needs a body with a revolute or prismatic joint, got body {bname!r}")
            if kind == "joint_reaction" and body.joint.drive != "prescribed":
                raise o.error("kind", f"joint_reaction needs a prescribed joint (drive: prescribed) on body {bname!r}")
        need_c, need_p, need_pp, need_m = OUTPUT_KINDS[kind]
        comp = COMPONENTS[o.string("component", choices=tuple(COMPONENTS))] if need_c else None
        point = o.string("point") if need_p else None
        pts = tuple(o.seq("points", length=2)) if need_pp else ()
        for i, p in enumerate(pts):
            if not isinstance(p, str):
                raise SceneError(f"{o.path}.points[{i}]: must be a point name, got {p!r}")
        mode = o.number("mode", min=1, integer=True) if need_m else None
        if kind.startswith("reaction") and motion.kind != "prescribed":
            raise o.error("kind", f"{kind} needs a prescribed frame motion (motion.type: prescribed)")
        if kind == "constraint_drift" and not loops:
            raise o.error("kind", "constraint_drift needs loop-closure joints (loops:)")
        if kind == "constraint_residual" and body.frame != "tisserand":
            raise o.error("kind", "constraint_residual needs frame: tisserand")
        out.append(Output(name, kind, bname, comp, point, pts, mode))
    return tuple(out)


def _simulation(r: Reader) -> Simulation:
    return Simulation(t_end=r.number("t_end", 1.0, min_exclusive=0),
                      n_output=r.number("n_output", 201, min=2, max=1_000_000, integer=True),
                      integrator=r.string("integrator", "idas", choices=INTEGRATORS),
                      rtol=r.number("rtol", 1e-8, min_exclusive=0, max=0.1),
                      atol=r.number("atol", 1e-10, min_exclusive=0),
                      rk_steps=r.number("rk_steps", 10, min=1, max=100000, integer=True),
                      max_num_steps=r.number("max_num_steps", 100000, min=1, integer=True))


def _analysis(r: Reader, params: dict) -> Analysis:
    time = r.number("time", None, min=0)
    nf = r.number("frequencies", 6, min=1, max=1000, integer=True)
    scale = r.number("frequency_scale", None, min_exclusive=0)
    if not r.has("sweep"):
        return Analysis(time, nf, None, (), scale)
    sw = r.sub("sweep")
    par = sw.string("parameter")
    if par not in params:
        raise sw.error("parameter", f"must name a scene parameter ({', '.join(params) or 'none defined'}), got {par!r}")
    if sw.has("values"):
        vals = tuple(check_number(v, f"{sw.path}.values[{i}]") for i, v in enumerate(sw.seq("values", min_length=1)))
    else:
        a, b = sw.number("start"), sw.number("stop")
        num = sw.number("num", 11, min=1, max=10000, integer=True)
        vals = tuple(a + (b - a) * i / max(num - 1, 1) for i in range(num))
    return Analysis(time, nf, par, vals, scale)
