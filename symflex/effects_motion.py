"""The bounds of each body's frame motion, for ``effects: auto`` (docs/effects.md).

A one-body scene's bounds come from its prescribed motion or its initial state (:func:`motion_bounds`).
A jointed body's frame moves with its joints, so the bounds that :mod:`symflex.effect_rules` needs
(max |omega|, |d omega/dt|, |v| and |a - g| of the frame origin) are not known before the scene is
simulated. :func:`with_jointed_motion` finds them from a cheap first run: the scene with every
flexible body replaced by a rigid body of the same mass, centre of mass, inertia and named points
(built through the normal pipeline into the same build cache, with outputs that record each
flexible body's angular velocity and frame origin), sampled on a fine grid and differentiated.
The flexible motion differs from the rigid one, so every bound is multiplied by :data:`SAFETY`;
the estimates that scale with Omega^2 grow by its square. The inputs follow their scene defaults:
a controller that drives them harder is not covered (the report says so).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import numpy as np

log = logging.getLogger(__name__)

SAFETY = 2.0            # factor on every bound of the rigid pre-run (the flexible motion differs from it)
PRE_RUN_SAMPLES = 2001  # output samples of the pre-run (the bounds' time resolution)
_SAMPLES = 2001         # time samples for the bounds of a prescribed motion


# ---------------------------------------------------------------------------
# one body: a prescribed motion, or the initial state of a free one
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MotionBounds:
    """Bounds of the frame motion over the run (inf: not known in advance)."""

    omega: float          # max |omega|, rad/s
    speed: float          # max |v| of the origin, m/s
    accel: float          # max |a| of the origin, plus |g| (jointed pre-run: max |a - g|), m/s^2
    omega_dot: float      # max |d omega / dt|
    rotating: bool        # omega not identically zero
    axis: tuple | None    # fixed rotation axis (body components) if known


UNBOUNDED = MotionBounds(math.inf, math.inf, math.inf, math.inf, True, None)   # a motion not known in advance


def prescribed_motion(scene):
    """A prescribed motion in CasADi: (time symbol t, angle theta(t), origin R(t))."""
    import casadi as ca

    from . import expr as ex
    t = ca.SX.sym("t")
    vals = {k: float(v) for k, v in scene.parameters.items()}
    vals["t"] = t
    th = ca.SX(ex.to_casadi(scene.motion.angle, vals))
    return t, th, ca.vertcat(*[ca.SX(ex.to_casadi(e, vals)) for e in scene.motion.position])


def motion_bounds(scene, body_at_rest: bool) -> MotionBounds:
    """Bounds of a one-body scene's frame motion: sampled from a prescribed motion, from the initial state
    of a free one."""
    return one_body_motion(scene, body_at_rest)[0]


def one_body_motion(scene, body_at_rest: bool):
    """(MotionBounds, where they came from) of a one-body scene's frame (see :func:`motion_bounds`)."""
    g = float(np.linalg.norm(scene.gravity))
    if scene.motion.kind == "prescribed":
        import casadi as ca
        t, th, R = prescribed_motion(scene)
        thd, Rd = ca.jacobian(th, t), ca.jacobian(R, t)
        thdd, Rdd = ca.jacobian(thd, t), ca.jacobian(Rd, t)
        f = ca.Function("bounds", [t], [thd, thdd, ca.norm_2(Rd), ca.norm_2(Rdd)])
        ts = np.linspace(0.0, scene.simulation.t_end, _SAMPLES)
        w, wd, v, a = (np.abs(np.array(x)).ravel() for x in f.map(_SAMPLES)(ts.reshape(1, -1)))
        rotating = ca.depends_on(th, t)
        mb = MotionBounds(float(w.max()), float(v.max()), float(a.max()) + g, float(wd.max()), bool(rotating),
                          tuple(float(x) for x in scene.motion.axis))
        return mb, (f"from the prescribed motion ({_SAMPLES} samples over {scene.simulation.t_end:g} s): "
                    f"max |omega| = {mb.omega:.3g} rad/s, max |domega/dt| = {mb.omega_dot:.3g} rad/s^2, "
                    f"max |v| = {mb.speed:.3g} m/s, max |a| + |g| = {mb.accel:.3g} m/s^2")
    ini = scene.initial
    om = float(np.linalg.norm(ini.angular_velocity))
    loaded = bool(scene.loads) or g > 0
    if body_at_rest and om == 0 and not loaded:
        return (MotionBounds(0.0, float(np.linalg.norm(ini.velocity)), 0.0, 0.0, False, None),
                "from the initial state: a free frame without loads that starts without rotation or modal motion")
    if loaded:
        return UNBOUNDED, "not bounded in advance: loads or gravity on a free frame"
    axis = tuple(float(x) / om for x in ini.angular_velocity) if om > 0 else None
    return (MotionBounds(om, float(np.linalg.norm(ini.velocity)), 0.0, 0.0, True, axis),
            f"from the initial state of a free frame without loads: |omega| = {om:.3g} rad/s")


# ---------------------------------------------------------------------------
# jointed scenes: a rigid pre-run
# ---------------------------------------------------------------------------


def flexible_bodies(scene) -> list:
    """Indices of the bodies with elastic coordinates (every source but ``rigid``)."""
    return [i for i, b in enumerate(scene.bodies) if b.source_type != "rigid"]


def rigid_stand_in(spec, index: int):
    """The rigid body with ``spec``'s mass, centre of mass, inertia and named points (at eta = 0).

    A body in a centroidal frame on a joint hangs on it by its point ``root``: the stand-in's origin is
    put there, so that the joint places it as the full model places the flexible body.

    Returns
    -------
    (BodySpec, str)
        The stand-in and the name of its point at the full model's frame origin.
    """
    from .bodies import build_body
    from .invariants import compute_invariants
    body = build_body(spec, f"bodies[{index}]")
    inv = compute_invariants(body)
    m = float(inv.mass)
    c = np.asarray(inv.c0, dtype=float) / m
    J0 = np.asarray(inv.J0, dtype=float)
    Jc = J0 - m * (c @ c * np.eye(3) - np.outer(c, c))        # central inertia (parallel axes)
    Jc = 0.5 * (Jc + Jc.T)
    shift = np.zeros(3)
    if spec.frame != "attached" and spec.joint is not None and spec.joint.type != "free" and "root" in body.points:
        shift = np.asarray(body.points["root"].position, dtype=float)
    frame_origin = (np.zeros(3) if spec.frame == "attached" else c) - shift
    pts = {k: [float(x) for x in np.asarray(p.position, dtype=float) - shift]
           for k, p in body.points.items() if k not in ("origin", "com")}
    name = "frame_origin"
    while name in pts:
        name += "_"
    pts[name] = [float(x) for x in frame_origin]
    src = dict(mass=m, com=[float(x) for x in c - shift], inertia=Jc.tolist(), points=pts)
    stand_in = replace(spec, source_type="rigid", source=src, frame="attached", damping_ratio=0.0,
                       rayleigh=(0.0, 0.0), initial_modes=(), initial_mode_rates=())
    return stand_in, name


def pre_run_scene(scene):
    """The scene with its flexible bodies made rigid, recording each one's angular velocity (body components)
    and frame origin (inertial), and nothing else.

    Returns
    -------
    (Scene, dict)
        The scene, and body name -> (angular velocity output names, position output names).
    """
    from .effects import EffectsSpec
    from .scene_types import Output
    bodies, outputs, names = list(scene.bodies), [], {}
    comps = (2,) if scene.planar else (0, 1, 2)
    for i in flexible_bodies(scene):
        b, point = rigid_stand_in(scene.bodies[i], i)
        bodies[i] = b
        w = [f"prerun_w{i}_{'xyz'[k]}" for k in comps]
        r = [f"prerun_r{i}_{'xyz'[k]}" for k in range(2 if scene.planar else 3)]
        outputs += [Output(nm, "angular_velocity", b.name, component=k) for nm, k in zip(w, comps)]
        outputs += [Output(nm, "position", b.name, component=k, point=point) for k, nm in enumerate(r)]
        names[b.name] = (w, r)
    sim = replace(scene.simulation, n_output=max(scene.simulation.n_output, PRE_RUN_SAMPLES))
    return replace(scene, name=f"{scene.name}_rigid_prerun", bodies=tuple(bodies), outputs=tuple(outputs),
                   simulation=sim, effects=EffectsSpec()), names


def _can_rotate(scene, index: int) -> bool:
    """Whether the body's frame can turn: some joint on its path to the ground turns, or some body on it
    is flexible (the section rotation at the joint point turns the child)."""
    by = {b.name: b for b in scene.bodies}
    b = scene.bodies[index]
    while True:
        j = b.joint
        if j is None or j.type not in ("prismatic", "fixed"):
            return True
        if j.parent == "ground":
            return False
        b = by[j.parent]
        if b.source_type != "rigid":
            return True


def bounds_from_samples(t, omega, position, gravity, safety: float = SAFETY):
    """Bounds of a frame's motion from samples: omega (n, 3) in body components, the origin's inertial
    position (n, 3); the rates by second-order finite differences (numpy.gradient).

    Returns
    -------
    (dict, dict)
        The raw maxima (omega, omega_dot, speed, accel: max |a - g|) and the same times ``safety``.
    """
    t = np.asarray(t, dtype=float)
    om, R = np.asarray(omega, dtype=float), np.asarray(position, dtype=float)
    omd = np.gradient(om, t, axis=0, edge_order=2)
    v = np.gradient(R, t, axis=0, edge_order=2)
    a = np.gradient(v, t, axis=0, edge_order=2) - np.asarray(gravity, dtype=float)
    raw = {"omega": float(np.linalg.norm(om, axis=1).max()), "omega_dot": float(np.linalg.norm(omd, axis=1).max()),
           "speed": float(np.linalg.norm(v, axis=1).max()), "accel": float(np.linalg.norm(a, axis=1).max())}
    return raw, {k: safety * x for k, x in raw.items()}


def _fixed_axis(om: np.ndarray):
    """The body-frame rotation axis if omega keeps one direction over the run (else None)."""
    n = np.linalg.norm(om, axis=1)
    if not n.max() > 0:
        return None
    k = om[int(np.argmax(n))] / n.max()
    off = np.linalg.norm(om - np.outer(om @ k, k), axis=1)
    return tuple(float(x) for x in k) if off.max() <= 1e-9 * n.max() else None


def with_jointed_motion(scene, cache=None, progress=None):
    """``scene`` with each flexible body's motion bounds in ``scene.effects.motion``, from a rigid pre-run.

    Only for ``effects: auto`` on a jointed scene with flexible bodies; any other scene is returned as is.

    Parameters
    ----------
    scene : Scene
    cache : Path, optional
        The build cache (default: :func:`symflex.pipeline.cache_root`); the pre-run's build is kept there.
    progress : callable, optional
        Receives one line per step (the pre-run's cost, then each body's bounds).

    Returns
    -------
    Scene
    """
    if scene.effects.mode != "auto" or not scene.jointed or not flexible_bodies(scene):
        return scene
    from .codegen import BuildError
    from .pipeline import build, prepare
    from .run import simulate_scene
    from .simulate import SimulationError
    say = progress or (lambda msg: None)
    pre, names = pre_run_scene(scene)
    say(f"effects auto: rigid pre-run of {scene.name} ({len(names)} flexible bod"
        f"{'y' if len(names) == 1 else 'ies'} made rigid) for the frame motion of each body")
    tic = time.perf_counter()
    try:
        prep = prepare(pre, cache)
        b = build(prep, cache, say)
        t_build = time.perf_counter() - tic
        tic = time.perf_counter()
        res = simulate_scene(prep, b)
    except (BuildError, SimulationError) as e:   # no bounds: every estimate keeps its effect
        why = f"not bounded: the rigid pre-run failed ({type(e).__name__}: {str(e).splitlines()[0][:200]})"
        log.warning("effects auto: %s", why)
        say(f"effects auto: {why}")
        return replace(scene, effects=replace(scene.effects, motion=tuple(
            (scene.bodies[i].name, UNBOUNDED, why) for i in flexible_bodies(scene))))
    t_sim = time.perf_counter() - tic
    cost = (f"pre-run build {t_build:.2f} s ({'reused' if b.reused else 'built'}), simulation {t_sim:.2f} s, "
            f"{len(res.t)} samples")
    say(f"effects auto: {cost}")
    log.info("effects auto: %s", cost)
    motion = []
    for i in flexible_bodies(scene):
        spec = scene.bodies[i]
        w_names, r_names = names[spec.name]
        om = np.zeros((len(res.t), 3))
        for nm, k in zip(w_names, (2,) if scene.planar else (0, 1, 2)):
            om[:, k] = res.output(nm)
        R = np.zeros((len(res.t), 3))
        for k, nm in enumerate(r_names):
            R[:, k] = res.output(nm)
        raw, bd = bounds_from_samples(res.t, om, R, scene.gravity)
        rotating = _can_rotate(scene, i)
        axis = (0.0, 0.0, 1.0) if scene.planar else _fixed_axis(om)
        mb = MotionBounds(bd["omega"] if rotating else 0.0, bd["speed"], bd["accel"],
                          bd["omega_dot"] if rotating else 0.0, rotating, axis)
        note = (f"from a rigid pre-run (flexible bodies made rigid, inputs at their defaults; {cost}): "
                f"max |omega| = {raw['omega']:.3g} rad/s, max |domega/dt| = {raw['omega_dot']:.3g} rad/s^2, "
                f"max |v| = {raw['speed']:.3g} m/s, max |a - g| = {raw['accel']:.3g} m/s^2 of the frame origin, "
                f"each x {SAFETY:g} (safety factor: the flexible motion differs from the rigid one)"
                + ("" if rotating else "; the frame cannot turn (prismatic and fixed joints on rigid bodies)"))
        say(f"effects auto, body {spec.name}: bounds {note}")
        motion.append((spec.name, mb, note))
    return replace(scene, effects=replace(scene.effects, motion=tuple(motion)))
