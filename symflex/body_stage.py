"""One body's numeric stage of ``pipeline.prepare``, cached by content.

The stage builds the body from its scene block (:func:`symflex.bodies.build_body`),
checks it against the scene (``planar``, the joint's root point), changes it to its
frame's basis and computes its invariants, with and without the stiffening terms;
after the effect decisions, the same for the body reduced to the modes kept. Each
result is kept in ``<build cache>/body-stages`` (:mod:`symflex.stage_cache`) under a
key of the body's whole parsed spec, the scene's ``planar`` flag, the modes kept and
the code: an unchanged body of an unchanged code is loaded, bit for bit, not recomputed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .bodies.base import ModalBody
from .validate import SceneError


def stage_directory(cache) -> Path | None:
    """Where ``prepare`` keeps body stages.

    Parameters
    ----------
    cache : path, None or False
        The build cache directory; None: ``pipeline.cache_root()``; False: nowhere.

    Returns
    -------
    Path or None
        ``<cache>/body-stages``, or None (every stage computed, none stored).
    """
    if cache is False:
        return None
    from .pipeline import cache_root
    from .stage_cache import STAGE_DIR
    return (Path(cache) if cache else cache_root()) / STAGE_DIR


def check_planar(body: ModalBody) -> None:
    """A planar scene's body: nodes at z = 0 and in-plane modes (SceneError otherwise)."""
    scale = max(np.abs(body.nodes).max(), 1e-300)
    if np.abs(body.nodes[:, 2]).max() > 1e-12 * scale:
        raise SceneError("planar: true needs a body in the xy plane (all nodes at z = 0)")
    if body.n_modes and np.abs(body.modes[:, :, 2]).max() > 1e-12 * max(np.abs(body.modes).max(), 1e-300):
        raise SceneError("planar: true needs in-plane modes; this body has out-of-plane (z) mode components "
                         "(for a beam, use planes: [y])")


def check_root(spec, body: ModalBody, path: str) -> None:
    """A body on a joint in a frame other than ``attached`` needs its material point ``root``."""
    if spec.frame != "attached" and spec.joint is not None and spec.joint.type != "free" \
            and "root" not in body.points:
        raise SceneError(f"{path}.frame: a body on a {spec.joint.type} joint in frame {spec.frame} hangs on its "
                         f"joint by its material point 'root' (the frame's origin is elsewhere), and this "
                         f"{spec.source_type} body has none: use frame: attached, or a beam (its root is x = 0)")


def basis(body: ModalBody, frame: str, axes, path: str):
    """(body in the basis of ``frame``, Tisserand axes, invariants); errors as SceneErrors at ``path``."""
    from .frames import transform_body
    from .invariants import compute_invariants
    try:
        body_t, caxes = transform_body(body, frame, axes)
        inv = compute_invariants(body_t)
    except ValueError as e:
        raise SceneError(f"{path}.frame: {frame}: {e}") from None
    if frame == "tisserand" and not caxes:
        raise SceneError(f"{path}.frame: tisserand needs a body with rotational inertia in its nodes")
    return body_t, caxes, inv


def body_stage(scene, index: int, stages: Path | None, keep: tuple | None = None, base: ModalBody | None = None,
               code: str | None = None):
    """The numeric stage of ``scene.bodies[index]``, loaded from ``stages`` or computed and stored there.

    Parameters
    ----------
    scene : Scene
    index : int
        The body's index in ``scene.bodies``.
    stages : Path or None
        The stage cache directory (:func:`stage_directory`); None: computed, not stored.
    keep : tuple of int, optional
        The modes kept (effect decisions); the stage is then that of ``base`` reduced to them.
    base : ModalBody, optional
        With ``keep``: the body as built (this function's first result without ``keep``).
    code : str, optional
        :func:`symflex.cache.code_digest`, if the caller has it.

    Returns
    -------
    tuple
        (body as built (None with ``keep``), body in its frame's basis, Tisserand axes, invariants,
        invariants of the linear kinematics (the same object without stiffening terms), cache status
        (``stage_cache.cached``)).
    """
    from .stage_cache import cached
    spec = scene.bodies[index]
    path = f"bodies[{index}]"
    axes = (2,) if scene.planar else (0, 1, 2)

    def compute():
        from .invariants import compute_invariants
        if keep is None:
            from .bodies import build_body
            body = build_body(spec, path)
            if scene.planar:
                check_planar(body)
            check_root(spec, body, path)
        else:
            from .effects import select_modes
            body = select_modes(base, list(keep))
        body_t, caxes, inv = basis(body, spec.frame, axes, path)
        inv_lin = compute_invariants(body_t.without_stiffening()) if inv.second_order else inv
        return body if keep is None else None, body_t, tuple(caxes), inv, inv_lin

    keep = None if keep is None else tuple(int(i) for i in keep)
    inputs = {"spec": spec, "planar": bool(scene.planar), "keep": keep}
    about = {"body": spec.name, "source": spec.source_type, "frame": spec.frame, "planar": bool(scene.planar),
             "keep": None if keep is None else list(keep)}
    value, status = cached(stages, "body", spec.name, inputs, compute, about, code)
    return (*value, status)
