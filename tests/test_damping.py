"""Structural damping against the damped-oscillator solution.

A cantilever at rest in a fixed frame vibrates freely in its clamped modes, which are
decoupled (Me, K and C diagonal); each modal coordinate must follow
eta(t) = eta0 e^{-zeta w t} (cos w_d t + zeta w / w_d sin w_d t), w_d = w sqrt(1 - zeta^2),
with zeta from damping_ratio (zeta) or from Rayleigh damping (zeta_j = alpha/(2 w_j) + beta w_j/2).
"""

import numpy as np
import pytest

from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import SceneError, parse_scene

SCENE = """
name: damped_{tag}
planar: true
bodies:
  - beam: {{length: 1.0, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y], modes: 2}}
    frame: attached
    {damping}
motion: {{type: prescribed, angle: "0"}}
initial: {{modes: [1.0e-3, 2.0e-4]}}
outputs:
  m1: {{kind: modal, mode: 1}}
  m2: {{kind: modal, mode: 2}}
simulation: {{t_end: 1.0, n_output: 401, integrator: idas, rtol: 1.0e-10, atol: 1.0e-13}}
"""


def oscillator(t, eta0, w, zeta):
    wd = w * np.sqrt(1 - zeta**2)
    return eta0 * np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta * w / wd * np.sin(wd * t))


def run(tag, damping):
    prep = prepare(parse_scene(SCENE.format(tag=tag, damping=damping), "."))
    res = simulate_scene(prep, build(prep))
    return res, 2 * np.pi * np.asarray(prep.body.frequencies_hz)


@pytest.mark.parametrize("tag, damping, zeta", [
    ("modal", "damping_ratio: 0.02", lambda w: np.full_like(w, 0.02)),
    ("rayleigh", "rayleigh: [0.5, 2.0e-5]", lambda w: 0.5 / (2 * w) + 2.0e-5 * w / 2),
])
def test_free_decay_matches_the_damped_oscillator(tag, damping, zeta):
    res, w = run(tag, damping)
    z = zeta(w)
    assert z.min() > 1e-3                      # the decay is visible over the run
    for k, eta0 in enumerate((1.0e-3, 2.0e-4)):
        ref = oscillator(res.t, eta0, w[k], z[k])
        got = res.output(f"m{k+1}")
        assert np.abs(got - ref).max() < 1e-6 * eta0, (k, np.abs(got - ref).max())


def test_rayleigh_rejects_negative_coefficients():
    with pytest.raises(SceneError, match=r"bodies\[0\].rayleigh\[1\]: must be >= 0"):
        parse_scene(SCENE.format(tag="bad", damping="rayleigh: [0.5, -1.0]"), ".")
