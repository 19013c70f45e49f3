"""``symflex modes``: modes.csv, campbell.csv and ``frequency_scale`` against the beam's own closed forms.

References computed here, not by symflex:
* clamped-free roots of 1 + cos b cosh b = 0 and pinned-free roots of tan b = tanh b, so that the
  non-rotating frequencies are omega_bar_k = b_k^2 (omega_bar = omega sqrt(rho A L^4 / EI));
* Southwell's coefficient of a mode, the Rayleigh quotient of the centrifugal tension
  N = rho A Omega^2 (L^2 - x^2) / 2 of a beam spinning about its root:
  K_1 = int_0^L (L^2 - x^2)/2 phi'^2 dx / int_0^L phi^2 dx (L = 1), so that omega^2 = omega_0^2 + K_1
  Omega^2 + O(Omega^4) (first-order perturbation of the eigenvalue);
* published values of the rotating cantilever (Wright et al. 1982) at lambda = 6 and 12.
"""

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from symflex.cli import main

ROOT = Path(__file__).resolve().parent.parent
CAMPBELL = ROOT / "examples" / "rotating_cantilever_campbell.yaml"
PUBLISHED = {6.0: (7.3604, 26.8091, 66.6840), 12.0: (13.1702, 37.6031, 79.6145)}
GAUSS = np.polynomial.legendre.leggauss(96)


def roots(ends, n):
    if ends == "clamped-free":
        g = lambda b: np.cos(b) + 1.0 / np.cosh(b)               # noqa: E731  (1 + cos b cosh b = 0)
        return np.array([brentq(g, (k + 0.3) * np.pi, (k + 0.8) * np.pi) for k in range(n)])
    g = lambda b: np.sin(b) * np.cosh(b) - np.cos(b) * np.sinh(b)   # noqa: E731  (tan b = tanh b)
    return np.array([brentq(g, (k + 1.1) * np.pi, (k + 1.4) * np.pi) for k in range(n)])


def slope(ends, b, x):
    """phi'(x) of the mode with root b (L = 1; any scaling)."""
    if ends == "clamped-free":
        s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        return b * (np.sinh(b * x) + np.sin(b * x) - s * (np.cosh(b * x) - np.cos(b * x)))
    return b * (np.cos(b * x) + np.sin(b) / np.sinh(b) * np.cosh(b * x))     # sin + (sin b/sinh b) sinh


def shape(ends, b, x):
    if ends == "clamped-free":
        s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        return np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x))
    return np.sin(b * x) + np.sin(b) / np.sinh(b) * np.sinh(b * x)


def southwell(ends, b):
    g, w = GAUSS
    x, w = 0.5 * (g + 1), 0.5 * w
    return (w @ (0.5 * (1 - x ** 2) * slope(ends, b, x) ** 2)) / (w @ shape(ends, b, x) ** 2)


def read_csv(path, ncols=None):
    """(header, numbers) of a csv file's first ``ncols`` columns (all without)."""
    with open(path) as fh:
        rows = [r[:ncols] for r in csv.reader(fh)]
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


def test_the_references():
    assert roots("clamped-free", 3) == pytest.approx([1.8751041, 4.6940911, 7.8547574], rel=1e-7)
    assert roots("pinned-free", 2) == pytest.approx([3.9266023, 7.0685828], rel=1e-7)
    assert southwell("clamped-free", roots("clamped-free", 1)[0]) == pytest.approx(1.1933, abs=1e-4)


@pytest.fixture(scope="module")
def campbell_cli(tmp_path_factory):
    out = tmp_path_factory.mktemp("modes")
    assert main(["modes", str(CAMPBELL), "--out", str(out), "-q"]) == 0
    return out


def test_campbell_csv_is_the_rotating_cantilever(campbell_cli):
    """The example's sweep lambda = 0..12 (unit beam, frequency_scale 1): at rest the Euler-Bernoulli
    roots squared, at small speed Southwell's coefficient, at lambda 6 and 12 the published values."""
    head, tab = read_csv(campbell_cli / "campbell.csv")
    assert head == ["lambda", "omega1_bar", "omega2_bar", "omega3_bar"]
    lam, w = tab[:, 0], tab[:, 1:]
    np.testing.assert_allclose(lam, np.arange(13.0))
    np.testing.assert_allclose(w[0], roots("clamped-free", 3) ** 2, rtol=1e-8)
    # omega_1^2 - omega_0^2 = K_1 lambda^2 + O(lambda^4): at lambda = 1 the O(lambda^4) term is 1e-3 of it
    k1 = southwell("clamped-free", roots("clamped-free", 1)[0])
    assert (w[1, 0] ** 2 - w[0, 0] ** 2) / lam[1] ** 2 == pytest.approx(k1, rel=2e-3)
    for lv, ref in PUBLISHED.items():
        np.testing.assert_allclose(w[int(lv)], ref, rtol=1e-3, err_msg=f"lambda = {lv}")
    assert np.all(np.diff(w[:, 0]) > 0)                        # stiffening: the curve rises


def test_modes_csv_is_the_linearization_at_the_scenes_speed(campbell_cli):
    """modes.csv at the scene's own lambda = 6 (analysis.time 1 s): frequencies in Hz, no damping."""
    head, tab = read_csv(campbell_cli / "modes.csv", 4)       # then dominant_body, share, share_<body>
    assert head == ["mode", "frequency_hz", "damping_ratio", "omega_bar"]     # frequency_scale 1 s
    np.testing.assert_array_equal(tab[:, 0], [1, 2, 3])
    np.testing.assert_allclose(2 * np.pi * tab[:, 1], PUBLISHED[6.0], rtol=1e-3)
    np.testing.assert_allclose(tab[:, 3], PUBLISHED[6.0], rtol=1e-3)
    assert np.abs(tab[:, 2]).max() < 1e-8
    assert (campbell_cli / "campbell.png").stat().st_size > 0


@pytest.mark.slow   # a build of its own (8 to 22 s)
def test_frequency_scale_makes_a_dimensional_beam_dimensionless(tmp_path):
    """An aluminium blade (L = 2 m) swept in Omega = lambda / s with frequency_scale s = sqrt(rho A L^4
    / EI): campbell.csv's omega_bar = omega s must be the unit beam's (dimensional analysis)."""
    L, E, rho, A, I = 2.0, 7.0e10, 2700.0, 1.0e-4, 8.0e-10
    s = float(np.sqrt(rho * A * L ** 4 / (E * I)))
    text = f"""
name: dimensional_blade
parameters: {{Om: 0.0}}
bodies:
  - name: blade
    beam: {{length: {L}, E: {E}, rho: {rho}, A: {A}, I: {I}, ends: clamped-free, planes: [z], modes: 6,
           geometric_stiffening: true}}
    frame: attached
motion: {{type: prescribed, axis: [0, 0, 1], angle: "Om*t"}}
simulation: {{t_end: 1.0}}
analysis:
  frequencies: 2
  frequency_scale: {s!r}
  sweep: {{parameter: Om, values: [0.0, {6.0 / s!r}, {12.0 / s!r}]}}
"""
    (tmp_path / "blade.yaml").write_text(text)
    assert main(["modes", str(tmp_path / "blade.yaml"), "--out", str(tmp_path / "out"), "-q"]) == 0
    head, tab = read_csv(tmp_path / "out" / "campbell.csv")
    assert head == ["Om", "omega1_bar", "omega2_bar"]
    np.testing.assert_allclose(tab[0, 1:], roots("clamped-free", 2) ** 2, rtol=1e-8)
    for i, lv in enumerate(PUBLISHED, start=1):
        np.testing.assert_allclose(tab[i, 1:], PUBLISHED[lv][:2], rtol=2e-3)
    # and modes.csv stays in Hz: the scene's Om = 0, omega_1 = b_1^2 / s
    _, m = read_csv(tmp_path / "out" / "modes.csv", ncols=2)
    assert 2 * np.pi * m[0, 1] == pytest.approx(roots("clamped-free", 1)[0] ** 2 / s, rel=1e-8)


@pytest.mark.slow   # a build of its own (8 to 22 s)
def test_a_spinning_pinned_free_beam_stiffens_by_its_southwell_coefficient(tmp_path):
    """Geometric stiffening with a pinned root: the flapwise modes of a pinned-free beam on a hub
    spinning at lambda (unit beam) rise as omega_k^2 = b_k^4 + K_k lambda^2, with K_k the Rayleigh
    quotient of the centrifugal tension over the pinned-free mode (computed here)."""
    text = CAMPBELL.read_text().replace("ends: clamped-free", "ends: pinned-free")
    text = text.replace("name: rotating_cantilever_campbell", "name: rotating_pinned_campbell")
    text = text.replace("sweep: {parameter: lambda, start: 0, stop: 12, num: 13}",
                        "sweep: {parameter: lambda, values: [0.0, 0.5]}")
    assert "pinned-free" in text and "values: [0.0, 0.5]" in text
    (tmp_path / "pinned.yaml").write_text(text)
    assert main(["modes", str(tmp_path / "pinned.yaml"), "--out", str(tmp_path / "out"), "-q"]) == 0
    _, tab = read_csv(tmp_path / "out" / "campbell.csv")
    b = roots("pinned-free", 2)
    np.testing.assert_allclose(tab[0, 1:3], b ** 2, rtol=1e-8)
    lam = tab[1, 0]
    K = np.array([southwell("pinned-free", bk) for bk in b])
    # the O(lambda^4) rest is (K lambda^2)^2 / (b^4 spacing) ~ 1e-4 relative here
    np.testing.assert_allclose((tab[1, 1:3] ** 2 - tab[0, 1:3] ** 2) / lam ** 2, K, rtol=2e-3)
