"""Kane, Ryan & Banerjee's spin-up beam against an independent nonlinear reference.

The reference (tests/spinup_reference.py) is a geometrically exact chain of
rigid segments and rotational springs: it keeps large rotations, so it has
centrifugal stiffening built in, and it shares no code with symflex. The
linear floating-frame model with geometric stiffening must follow it; the
same model without stiffening must diverge once the hub speed passes the
first bending frequency (2.91 rad/s < 4 rad/s).
"""

from pathlib import Path

import numpy as np
import pytest

import spinup_reference as ref_model
from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def reference():
    t = np.linspace(0.0, 20.0, 401)
    return t, ref_model.tip_deflection(t, n_segments=40), ref_model.hub_torque(t, n_segments=40)


def _run(example):
    prep = prepare(load_scene(ROOT / "examples" / f"{example}.yaml"))
    return simulate_scene(prep, build(prep))


def test_stiffened_model_follows_the_nonlinear_reference(reference):
    t, tip_ref, torque_ref = reference
    res = _run("spin_up_beam")
    np.testing.assert_allclose(res.t, t)
    tip = res.output("tip_deflection")
    # measured: 4.5e-4 m against a 0.534 m peak (the N = 40 reference is itself ~2e-4 m off)
    assert np.abs(tip - tip_ref).max() < 1.5e-3
    assert np.abs(tip).max() == pytest.approx(np.abs(tip_ref).max(), rel=5e-3)
    # measured 8e-3 N m against an 18.4 N m peak
    assert np.abs(res.output("hub_torque") - torque_ref).max() < 5e-2


def test_unstiffened_model_diverges(reference):
    t, tip_ref, _ = reference
    res = _run("spin_up_beam_unstiffened")
    tip = res.output("tip_deflection")
    assert np.abs(tip_ref).max() < 0.6
    assert np.abs(tip[-1]) > 100.0          # the linear model's softening instability
    # it follows the reference while the hub is slow, and departs once Omega passes omega_1
    slow = t < 2.0
    assert np.abs(tip[slow] - tip_ref[slow]).max() < 5e-3


def test_axial_tip_deflection_is_the_foreshortening():
    """The tip's axial deflection output (component x) carries the second-order shapes: it follows the
    reference's hub-frame tip x minus L (the inextensible beam's foreshortening, about -2 cm here),
    which the linear modes alone (zero axial displacement) would miss entirely."""
    t = np.linspace(0.0, 10.0, 101)
    ax_ref = ref_model.tip_axial(t, n_segments=40) - 8.0
    text = (ROOT / "examples" / "spin_up_beam.yaml").read_text().replace(
        "  hub_torque: {kind: reaction_torque, component: z}",
        "  tip_axial: {kind: deflection, point: tip, component: x}").replace(
        "t_end: 20.0", "t_end: 10.0").replace("n_output: 401", "n_output: 101").replace(
        "name: spin_up_beam", "name: spin_up_axial")
    from symflex.scene import parse_scene
    prep = prepare(parse_scene(text, ROOT / "examples"))
    ax = simulate_scene(prep, build(prep)).output("tip_axial")
    assert np.abs(ax_ref).max() > 1e-2
    assert np.abs(ax - ax_ref).max() < 2e-3 * np.abs(ax_ref).max()     # measured 1.1e-5 m of 2.05e-2 m
