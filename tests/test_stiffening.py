"""Geometric (centrifugal) stiffening, against published tables and exact identities.

Rotating uniform cantilever, hub radius 0, flapwise bending: dimensionless
natural frequencies omega_bar = omega sqrt(rho A L^4 / EI) against
lambda = Omega sqrt(rho A L^4 / EI), from Wright, Smith, Thresher & Wang
(1982) and Hodges & Rutkowski (1981).
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from symflex.linearize import campbell, linear_modes
from symflex.pipeline import build, prepare
from symflex.scene import load_scene, parse_scene

ROOT = Path(__file__).resolve().parent.parent
PUBLISHED = {  # lambda: first three omega_bar
    0: (3.5160, 22.0345, 61.6972),
    6: (7.3604, 26.8091, 66.6840),
    12: (13.1702, 37.6031, 79.6145),
}


@pytest.fixture(scope="module")
def flapwise():
    prep = prepare(load_scene(ROOT / "examples" / "rotating_cantilever_campbell.yaml"))
    return prep, build(prep)


def test_rotating_cantilever_matches_published_tables(flapwise):
    prep, b = flapwise
    modes = campbell(prep, b, "lambda", list(PUBLISHED))
    for (lam, ref), m in zip(PUBLISHED.items(), modes):
        got = 2 * np.pi * m.frequencies_hz[:3]      # unit beam: omega_bar = omega
        np.testing.assert_allclose(got, ref, rtol=1e-3, err_msg=f"lambda = {lam}")
        assert np.abs(m.damping_ratios[:3]).max() < 1e-8


def test_southwell_coefficient_for_slow_rotation(flapwise):
    """omega_1^2 ~ omega_0^2 + 1.193 Omega^2 for small Omega (Southwell; docs/theory.md section 6)."""
    prep, b = flapwise
    w0 = 2 * np.pi * linear_modes(prep, b, parameters={"lambda": 0.0}).frequencies_hz[0]
    lam = 0.2
    w1 = 2 * np.pi * linear_modes(prep, b, parameters={"lambda": lam}).frequencies_hz[0]
    assert (w1**2 - w0**2) / lam**2 == pytest.approx(1.193, abs=2e-3)


def test_without_stiffening_flapwise_frequencies_do_not_rise(flapwise):
    prep, _ = flapwise
    sc = prep.scene
    src = dict(sc.body.source, geometric_stiffening=False)
    sc2 = replace(sc, bodies=(replace(sc.body, source=src),))
    p2 = prepare(sc2)
    m = linear_modes(p2, build(p2), parameters={"lambda": 6.0})
    np.testing.assert_allclose(2 * np.pi * m.frequencies_hz[:3], PUBLISHED[0], rtol=1e-3)


def test_in_plane_bending_feels_centrifugal_softening():
    """In-plane (chordwise) bending: omega_inplane^2 = omega_flap^2 - Omega^2, mode by mode."""
    text = (ROOT / "examples" / "rotating_cantilever_campbell.yaml").read_text()
    flap = prepare(parse_scene(text, "."))
    inpl = prepare(parse_scene(text.replace("planes: [z]            # flapwise", "planes: [y]"), "."))
    for lam in (3.0, 8.0):
        wf = 2 * np.pi * linear_modes(flap, build(flap), parameters={"lambda": lam}).frequencies_hz[:4]
        wi = 2 * np.pi * linear_modes(inpl, build(inpl), parameters={"lambda": lam}).frequencies_hz[:4]
        np.testing.assert_allclose(wi**2, wf**2 - lam**2, rtol=1e-9)
