"""Body sources: each returns a :class:`~symflex.bodies.base.ModalBody`."""

from __future__ import annotations

from ..validate import SceneError
from .base import MaterialPoint, ModalBody


def build_body(spec, path: str = "bodies[0]") -> ModalBody:
    """Build the body a scene's :class:`~symflex.scene.BodySpec` describes.

    Errors from the sources name their argument; they are re-raised with the
    scene path in front.
    """
    src = dict(spec.source)
    key = f"{path}.{spec.source_type}"
    try:
        if spec.source_type == "beam":
            from .beam import beam_body
            return beam_body(spec.name, **src)
        if spec.source_type == "rigid":
            from .rigid import rigid_body
            return rigid_body(spec.name, **src)
        if spec.source_type == "lumped":
            from .lumped import lumped_body
            return lumped_body(spec.name, **src)
        from .fe import fe_body, load_fe
        files = (src.pop("file"),) if "file" in src else (src.pop("mass"), src.pop("stiffness"), src.pop("nodes"))
        dofs = src.pop("dofs", None)
        return fe_body(spec.name, **load_fe(*files, dof_layout=dofs), **src)
    except SceneError:
        raise
    except (ValueError, OSError) as e:
        raise SceneError(f"{key}: {e}") from None


__all__ = ["MaterialPoint", "ModalBody", "build_body"]
