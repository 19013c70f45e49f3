"""A rigid body: one node at the centre of mass carrying the mass, its inertia as central inertia, no modes."""

from __future__ import annotations

import numpy as np

from .base import MaterialPoint, ModalBody


def rigid_body(name, *, mass, com=(0.0, 0.0, 0.0), inertia=((0.0, 0.0, 0.0),) * 3, points=None) -> ModalBody:
    """Rigid body of ``mass`` (kg) with centre of mass ``com`` and inertia tensor ``inertia`` about it (kg m^2).

    Named points: ``origin``, ``com`` and the given ``points`` (name -> position, m).
    """
    com = np.asarray(com, dtype=float).reshape(3)
    I = np.asarray(inertia, dtype=float).reshape(3, 3)
    if not mass > 0:
        raise ValueError(f"mass: must be > 0, got {mass}")
    if np.abs(I - I.T).max() > 1e-12 * max(np.abs(I).max(), 1e-300):
        raise ValueError("inertia: must be symmetric")
    if np.linalg.eigvalsh(I).min() < -1e-12 * max(np.abs(I).max(), 1e-300):
        raise ValueError("inertia: must be positive semi-definite")
    pts = {"origin": np.zeros(3), "com": com}
    for k, v in (points or {}).items():
        if k in pts:
            raise ValueError(f"points: name {k!r} is reserved (origin, com)")
        pts[k] = np.asarray(v, dtype=float).reshape(3)
    body = ModalBody(name=name, nodes=com.reshape(1, 3), mass_form=np.array([[float(mass)]]),
                     modes=np.zeros((0, 1, 3)), stiffness=np.zeros((0, 0)), central_inertia=I,
                     points={k: MaterialPoint(v, np.zeros((0, 3)), np.zeros((0, 3))) for k, v in pts.items()},
                     frequencies_hz=np.zeros(0), source=f"rigid body, m={mass:g} kg")
    body.check()
    return body
