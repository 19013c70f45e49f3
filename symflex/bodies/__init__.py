"""Body sources: each returns a :class:`~symflex.bodies.base.ModalBody`.

The registry of body sources
----------------------------
A scene body names its source with exactly one key (``beam``, ``lumped``,
``fe``, ``rigid``); the module of that key parses the block under it and
builds the body. :data:`SOURCE_MODULES` maps each key to its module in this
package, in the order scene messages list them; a module is imported the
first time it is used. A source module provides (see :class:`SceneSource`):

``SCENE_KEYS``
    The keys its block may hold.
``parse_scene_source(s, directory)``
    Validates the block (a :class:`~symflex.validate.Reader` at
    ``bodies[i].<key>``) and returns the keyword arguments of ``from_scene``.
``from_scene(name, source)``
    Builds the :class:`ModalBody` from them.
``constrained(source)`` (optional)
    Whether the body is held (clamped, pinned) so that it has no free-free
    modes (``frame: free_modes`` is then an error); without it, never.

Adding a source means writing its module and adding one entry to
:data:`SOURCE_MODULES`; the scene parser needs no change.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import Protocol

from ..validate import Reader, SceneError
from .base import MaterialPoint, ModalBody

SOURCE_MODULES = {"beam": "beam", "lumped": "lumped", "fe": "fe", "rigid": "rigid"}
"""Scene source key -> module of this package that parses and builds it."""

SOURCES = tuple(SOURCE_MODULES)


class SceneSource(Protocol):
    """What a body source module provides to the registry (module-level names)."""

    SCENE_KEYS: tuple

    def parse_scene_source(self, s: Reader, directory: Path) -> dict:
        """Validate the source block ``s``; return the keyword arguments of :meth:`from_scene`.

        Parameters
        ----------
        s : Reader
            The block; its errors are :class:`SceneError` naming the field
            (``s.path`` + key), the value and what is expected.
        directory : Path
            The scene's directory (files the block names lie under it).

        Returns
        -------
        dict
            Stored as ``BodySpec.source``.
        """

    def from_scene(self, name: str, source: dict) -> ModalBody:
        """Build the body named ``name`` from the keyword arguments ``source``."""

    def constrained(self, source: dict) -> bool:
        """Whether the body is held, so that it has no free-free modes (optional)."""


def source_module(kind: str) -> SceneSource:
    """The module of body source ``kind``, imported on first use.

    Parameters
    ----------
    kind : str
        A key of :data:`SOURCE_MODULES`.

    Returns
    -------
    module

    Raises
    ------
    ValueError
        If ``kind`` is not a registered source.
    """
    if kind not in SOURCE_MODULES:
        raise ValueError(f"unknown body source {kind!r}; expected one of {', '.join(SOURCES)}")
    module: ModuleType = importlib.import_module(f".{SOURCE_MODULES[kind]}", __name__)
    return module


def parse_source(kind: str, s: Reader, directory: Path) -> dict:
    """Parse a body's source block with its source module.

    Parameters
    ----------
    kind : str
        The source key (one of :data:`SOURCES`).
    s : Reader
        The block (path ``bodies[i].<kind>``).
    directory : Path
        The scene's directory.

    Returns
    -------
    dict
        The validated keyword arguments (``BodySpec.source``).

    Raises
    ------
    SceneError
        On an invalid block (unknown keys are reported by the scene's final
        :meth:`~symflex.validate.Reader.finish`).
    RuntimeError
        If the module read a key it does not declare in ``SCENE_KEYS``.
    """
    module = source_module(kind)
    s.declare(module.SCENE_KEYS)      # an unknown key's message lists them all, read or not
    source = module.parse_scene_source(s, directory)
    undeclared = sorted(map(str, s.used - set(module.SCENE_KEYS)))
    if undeclared:
        raise RuntimeError(f"body source {kind!r} reads keys missing from its SCENE_KEYS: {', '.join(undeclared)}")
    return source


def constrained(kind: str, source: dict) -> bool:
    """Whether a body of source ``kind`` with keyword arguments ``source`` is held (no free-free modes).

    Parameters
    ----------
    kind : str
        The source key.
    source : dict
        Its validated keyword arguments.

    Returns
    -------
    bool
    """
    check = getattr(source_module(kind), "constrained", None)
    return bool(check(source)) if check is not None else False


def build_body(spec, path: str = "bodies[0]") -> ModalBody:
    """Build the body a scene's :class:`~symflex.scene.BodySpec` describes.

    Parameters
    ----------
    spec : BodySpec
        The body (``source_type`` names its source, ``source`` holds the
        keyword arguments).
    path : str
        The body's scene path, for messages.

    Returns
    -------
    ModalBody

    Raises
    ------
    SceneError
        Errors from the sources name their argument; they are re-raised with
        the scene path in front.
    """
    key = f"{path}.{spec.source_type}"
    try:
        return source_module(spec.source_type).from_scene(spec.name, dict(spec.source))
    except SceneError:
        raise
    except (ValueError, OSError) as e:
        raise SceneError(f"{key}: {e}") from None


__all__ = ["MaterialPoint", "ModalBody", "SOURCES", "SOURCE_MODULES", "SceneSource", "build_body", "constrained",
           "parse_source", "source_module"]
