"""Hard cases: stiff scenes and large motions stay stable and accurate, each against a reference that
shares no code with symflex (benchmarks/bench_hard_cases.py prints the same cases as a table).

* a spinning rod whose axial modes are 150 to 750 times faster than its first bending mode: the
  stretch under the centrifugal load against the closed form of the spinning rod;
* the spin-up beam driven to 1.5 and 2 times the speed of the bundled scene (tip deflections of
  0.75 and 0.93 m on 8 m): the fourth-order model against the rigid-segment reference.
"""

from pathlib import Path

import numpy as np
import pytest

import spinup_reference as ref_model
from symflex.run import run_scene
from symflex.scene import parse_scene

ROOT = Path(__file__).resolve().parent.parent

STIFF_AXIAL = """\
name: stiff_axial_spin_{n}
parameters: {{Om: 30.0, Ts: 0.5}}
bodies:
  - name: rod
    beam: {{length: 1.0, E: 2.1e+11, rho: 7850.0, A: 1.0e-4, I: 8.333e-10, ends: clamped-free,
           planes: [y], modes: 2, axial_modes: {n}}}
    damping_ratio: 0.05
planar: true
motion:
  type: prescribed
  axis: [0, 0, 1]
  angle: "piecewise(t <= Ts, Om/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Om*(t - Ts/2))"
outputs:
  tip_axial: {{kind: deflection, point: tip, component: x}}
simulation: {{t_end: 2.0, n_output: 201, integrator: idas, rtol: 1.0e-8, atol: 1.0e-12}}
"""


def spinning_rod_stretch(E, rho, L, Om):
    """Tip stretch of a rod clamped at the axis and spinning at Om: u'' + k^2 (x + u) = 0, u(0) = 0,
    u'(L) = 0, k = Om sqrt(rho / E), so u(L) = tan(k L) / k - L."""
    k = Om * np.sqrt(rho / E)
    return np.tan(k * L) / k - L


def test_stiff_axial_modes_settle_on_the_spinning_rod_stretch():
    """First bending 8.4 Hz, axial modes 1.3, 3.9 and 6.5 kHz; 5 % modal damping. After the spin-up the
    tip stretch is the spinning rod's, converging with the axial modes (1: 1.5e-2, 3: 8.9e-4 relative)."""
    exact = spinning_rod_stretch(2.1e11, 7850.0, 1.0, 30.0)
    errs, steps = {}, {}
    for n in (1, 3):
        r = run_scene(parse_scene(STIFF_AXIAL.format(n=n), ROOT / "examples"), out=None)
        steps[n] = r.result.stats["nsteps"]
        errs[n] = abs(r.result.output("tip_axial")[-1] / exact - 1)
    assert errs[3] < 2e-3 and errs[1] < 3e-2 and errs[3] < errs[1] / 5
    # The stiffest mode is the last axial one, f_n = (2n - 1) c / 4L (clamped-free rod, c = sqrt(E/rho)):
    # 3 axial modes make it 5 times faster than 1 does. A method whose step the stiffest mode sets (an
    # explicit one at its stability limit, h <= 2.8 / omega_max for RK4) would take 5 times more steps;
    # an implicit one's steps are set by the accuracy of the slow motion (measured 21776 and 27691).
    stiffest = {n: (2 * n - 1) * np.sqrt(2.1e11 / 7850.0) / 4.0 for n in steps}
    assert stiffest[3] / stiffest[1] == pytest.approx(5.0)
    assert steps[3] / steps[1] < 0.4 * stiffest[3] / stiffest[1], steps


def _fast_spin_up(example: str, Os: float, spin_at: float | None = None):
    text = (ROOT / "examples" / f"{example}.yaml").read_text().replace("Os: 4.0", f"Os: {Os}")
    text = text.replace(f"name: {example}", f"name: {example}_os{int(Os)}")
    if spin_at is not None:
        text = text.replace("spin: [0, 0, 3.0]", f"spin: [0, 0, {spin_at}]")
    return run_scene(parse_scene(text, ROOT / "examples"), out=None).result


@pytest.mark.parametrize("Os, bound2, bound4", [
    (6.0, 2.5e-3, 2.5e-4),                                       # measured 2.0e-3 and 1.5e-4
    pytest.param(8.0, 4.0e-3, 1.2e-3, marks=pytest.mark.slow),   # measured 3.5e-3 and 8.3e-4
])
def test_fast_spin_up_stays_close_to_the_reference(Os, bound2, bound4):
    """The spin-up at 1.5x and 2x the scene's final speed (2 and 2.7 times the first bending frequency):
    the second-order model drifts off by millimetres, the fourth-order one with modes at 3/4 of the final
    speed stays 4 to 13 times closer."""
    t = np.linspace(0.0, 20.0, 401)
    ref = ref_model.tip_deflection(t, n_segments=80, extrapolate=True, Omega_s=Os)
    e2 = np.abs(_fast_spin_up("spin_up_beam", Os).output("tip_deflection") - ref).max()
    e4 = np.abs(_fast_spin_up("spin_up_beam_fourth_order", Os, 0.75 * Os).output("tip_deflection") - ref).max()
    assert np.abs(ref).max() > 0.7
    assert e2 < bound2 and e4 < bound4 and e4 < e2 / 3
