"""The initial state of a scene in its model's state layout, and its consistent version.

Works from the scene and the layout's names alone (no equations), so a cached run needs neither
sympy nor a rebuild.
"""

from __future__ import annotations

import math

import numpy as np

from .system import initial_modal, joints, name_prefix
from .validate import SceneError


def _quat_matrix(q) -> np.ndarray:
    qw, qx, qy, qz = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
                     [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
                     [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]])


def _root_values(scene) -> dict:
    """A free root's state entries from the scene's ``initial`` block (velocities in body components)."""
    ini = scene.initial
    A = _quat_matrix(ini.quaternion)
    vB = A.T @ np.array(ini.velocity, dtype=float)
    om = ini.angular_velocity
    if scene.planar:
        qw, qz = ini.quaternion[0], ini.quaternion[3]
        return {"R_x": ini.position[0], "R_y": ini.position[1], "theta": 2 * math.atan2(qz, qw),
                "v_x": vB[0], "v_y": vB[1], "omega_z": om[2]}
    vals = {f"R_{a}": v for a, v in zip("xyz", ini.position)}
    vals.update({f"quat_{a}": v for a, v in zip("wxyz", ini.quaternion)})
    vals.update({f"v_{a}": v for a, v in zip("xyz", vB)})
    vals.update({f"omega_{a}": v for a, v in zip("xyz", om)})
    return vals


def _joint_values(j) -> dict:
    if j.type == "free":
        return {}
    if j.type == "spherical":
        return {"quat_rel_w": 1.0, **{f"omega_rel_{a}": v for a, v in zip("xyz", j.omega0)}}
    return {"q": j.q0, "u": j.u0}


def initial_state(layout, scene) -> np.ndarray:
    """x0 from the scene's initial block, joints and bodies (before any constraint projection)."""
    x = np.zeros(len(layout.x))
    idx = {nm: i for i, nm in enumerate(layout.x)}
    js = joints(scene)
    for b in scene.bodies:
        pre = name_prefix(scene, b.name)
        j = js[b.name]
        vals = _root_values(scene) if j.type == "free" and j.parent == "ground" else _joint_values(j)
        for k, v in vals.items():
            if pre + k in idx:
                x[idx[pre + k]] = v
        modes, rates = initial_modal(scene, b)
        for key, vals_ in (("eta", modes), ("etadot", rates)):
            for i, v in enumerate(vals_):
                nm = f"{pre}{key}_{i+1}"
                if nm not in idx:
                    where = f"bodies: body {b.name} has" if scene.jointed else "initial.modes: the body has"
                    raise SceneError(f"{where} fewer modes than its initial "
                                     f"{'modes' if key == 'eta' else 'mode_rates'} ({len(vals_)} values)")
                x[idx[nm]] = v
    return x


def consistent_x0(model, scene, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``x0`` made to satisfy the model's constraints: the Tisserand condition projected on the
    rotation-mode rates, the loop closure fitted (:func:`symflex.loops.fit_loops`)."""
    from .loops import fit_loops
    if any(b.frame == "tisserand" for b in scene.bodies):
        x0 = np.array(model.function("tisserand_project")(0.0, x0, p, model.u_or_default(0.0, p))).ravel()
    return fit_loops(model.function("loops") if scene.loops else None, model.layout, scene, x0, p,
                     u=model.u_or_default(0.0, p))
