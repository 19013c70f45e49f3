"""The validated scene: frozen dataclasses and the keyword tables the parser checks against.

:mod:`symflex.scene` builds these from a scene file and re-exports them; every
key, its unit and its default are documented in ``docs/scenes.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .bodies import SOURCES
from .effects import EffectsSpec

__all__ = ["SOURCES", "JOINTS", "LOOPS", "INTEGRATORS", "OUTPUT_KINDS", "JOINT_OUTPUTS", "COMPONENTS",
           "FORCE_TYPES", "QUANTITY_KINDS", "Joint", "FlexibleJoint", "Loop", "BodySpec", "Motion", "Initial", "Load",
           "ForceElement", "Quantity", "Output", "Simulation", "Analysis", "Scene"]

JOINTS = ("revolute", "prismatic", "spherical", "fixed", "free")
LOOPS = ("revolute", "spherical")
INTEGRATORS = ("idas", "cvodes", "adams", "rk", "idas_c")  # adams: CVODES with Adams-Moulton; idas_c: the generated C driver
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
    "element_force": (False, False, False, False),
    "element_power": (False, False, False, False),
}
JOINT_OUTPUTS = ("joint_coordinate", "joint_rate", "joint_reaction")
COMPONENTS = {"x": 0, "y": 1, "z": 2}
ELEMENT_OUTPUTS = ("element_force", "element_power")
FORCE_TYPES = ("spring_damper", "joint")
#: Read-only quantities of the motion that loads, force drives and force laws may name (docs/forces.md):
#: kind -> (needs point, needs component, needs mode).
QUANTITY_KINDS = {"joint_coordinate": (False, False, False), "joint_rate": (False, False, False),
                  "position": (True, True, False), "velocity": (True, True, False),
                  "modal": (False, False, True), "modal_rate": (False, False, True)}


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
    flexible: "FlexibleJoint | None" = None   # a motor behind a torsional spring (Spong), expanded by the parser


@dataclass(frozen=True)
class FlexibleJoint:
    """A revolute joint's elastic transmission (Spong 1987): a motor of inertia ``motor_inertia`` (reflected to
    the joint side) behind a torsional spring of ``stiffness`` and ``damping``; the drive acts on the motor."""

    stiffness: object            # expressions of the scene's parameters
    damping: object
    motor_inertia: float
    motor_q0: float | None = None    # None: the joint's q0 (the spring starts relaxed)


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
class ForceElement:
    """A passive element (docs/forces.md). ``spring_damper``: between material point ``point_a`` of ``body_a``
    and ``point_b`` of ``body_b`` (``ground``: an inertial position); its elongation is the distance minus
    ``rest``. ``joint``: on the joint coordinate of ``body_a`` (minus that of ``body_b`` if given); its
    elongation is the coordinate difference minus ``rest`` (the offset). The tension is ``force`` (an
    expression of ``elongation``, ``elongation_rate``, the quantities, parameters, inputs and t) or
    preload + stiffness elongation + damping elongation_rate; the linear part's potential enters U."""

    name: str
    type: str
    body_a: str
    point_a: object = None
    body_b: str = ""
    point_b: object = None
    stiffness: object = None     # expressions (scene parameters and inputs)
    damping: object = None
    rest: object = None
    preload: object = None
    force: object = None         # the general law, replacing the linear one
    origin: str = ""             # "" or the flexible joint it came from (bodies[i].joint.flexible)

    @property
    def potential(self) -> bool:
        """Whether the element's force has a potential (a linear spring: stiffness and preload)."""
        return self.force is None


@dataclass(frozen=True)
class Quantity:
    """A named, read-only quantity of the motion (``quantities``), usable in load, drive and force expressions."""

    name: str
    kind: str
    body: str
    point: str | None = None
    component: int | None = None
    mode: int | None = None


@dataclass(frozen=True)
class Output:
    name: str
    kind: str
    body: str = ""
    component: int | None = None
    point: str | None = None
    points: tuple = ()
    mode: int | None = None
    element: str = ""            # element_force, element_power: the force element's name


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
    inputs: tuple = ()                   # scene_inputs.Input, in the order of u
    forces: tuple = ()                   # ForceElement: springs, dampers, joint elements
    quantities: tuple = ()               # Quantity: what state-dependent expressions may name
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
