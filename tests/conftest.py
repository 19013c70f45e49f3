"""Shared test setup: one build cache per test session (builds are reused across tests)."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="session", autouse=True)
def _build_cache(tmp_path_factory):
    if "SYMFLEX_CACHE" not in os.environ:
        os.environ["SYMFLEX_CACHE"] = str(tmp_path_factory.mktemp("symflex-cache"))
    yield Path(os.environ["SYMFLEX_CACHE"])


@pytest.fixture
def examples_dir():
    return EXAMPLES
