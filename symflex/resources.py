"""Where the bundled templates and example scenes are.

In a wheel they are installed as ``symflex/templates`` and
``symflex/examples``; in a source checkout (and an editable install) they
are the top-level ``templates/`` and ``examples/`` directories.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent


def _find(name: str) -> Path:
    for cand in (_HERE / name, _HERE.parent / name):
        if cand.is_dir():
            return cand
    raise FileNotFoundError(f"symflex installation is missing its {name}/ directory")


def templates_dir() -> Path:
    return _find("templates")


def examples_dir() -> Path:
    return _find("examples")


def default_scene() -> Path:
    return examples_dir() / "two_mass.yaml"
