"""``effects: auto`` on jointed scenes (docs/effects.md, "auto on jointed scenes").

Each flexible body's frame-motion bounds come from a rigid pre-run of the scene; the checks here are against
closed forms (a circle traced at a known rate, a uniform beam's mass and inertia, a prescribed hub's rate) and,
in the slow tests, against the full model (``effects: all``) simulated on the two-link arm and the slider-crank.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from symflex.effects_motion import SAFETY, bounds_from_samples, pre_run_scene, rigid_stand_in
from symflex.invariants import compute_invariants
from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import parse_scene

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
TOL = 0.02     # the default effects_tolerance


def test_bounds_of_a_point_on_a_circle_at_a_growing_rate():
    """A frame turning about z at omega(t) = w0 + b t, its origin on a circle of radius r about the axis, under
    gravity g: max |omega| = w0 + b T, |domega/dt| = b, |v| = r (w0 + b T), |a - g| from the tangential r b and
    the centripetal r omega^2 accelerations (closed forms)."""
    w0, b, r, T = 1.0, 3.0, 0.4, 2.0
    g = np.array([0.0, -9.81, 0.0])
    t = np.linspace(0.0, T, 2001)
    th = w0 * t + 0.5 * b * t**2
    om = np.zeros((t.size, 3))
    om[:, 2] = w0 + b * t
    R = r * np.stack([np.cos(th), np.sin(th), np.zeros_like(t)], axis=1)
    raw, bd = bounds_from_samples(t, om, R, g, safety=2.0)
    w = w0 + b * t
    a = r * np.stack([-b * np.sin(th) - w**2 * np.cos(th), b * np.cos(th) - w**2 * np.sin(th), 0 * t], axis=1) - g
    assert raw["omega"] == pytest.approx(w0 + b * T, rel=1e-12)
    assert raw["omega_dot"] == pytest.approx(b, rel=1e-9)
    h2 = ((w0 + b * T) * (t[1] - t[0]))**2    # second-order differences: relative error O((omega dt)^2)
    assert raw["speed"] == pytest.approx(r * (w0 + b * T), rel=h2)
    assert raw["accel"] == pytest.approx(np.linalg.norm(a, axis=1).max(), rel=h2)
    assert bd == pytest.approx({k: 2.0 * v for k, v in raw.items()})


def test_the_rigid_stand_in_of_a_beam_has_its_mass_centre_and_inertia():
    """The stand-in of the arm's first link: a uniform beam of rho A = 0.2 kg/m and l = 0.5 m has m = 0.1 kg,
    its centre at l/2 and J_zz = m l^2 / 3 + rho I l about its root (the section's rotary inertia); the
    named points (its tip, where the next hub hangs) keep their places."""
    sc = parse_scene((EX / "two_link_arm.yaml").read_text(), EX)
    i = [b.name for b in sc.bodies].index("link1")
    stand_in, origin = rigid_stand_in(sc.bodies[i], i)
    assert stand_in.source_type == "rigid" and origin == "frame_origin"
    from symflex.bodies import build_body
    inv = compute_invariants(build_body(stand_in))
    m, L = 0.2 * 0.5, 0.5
    assert inv.mass == pytest.approx(m, rel=1e-9)
    assert inv.c0 / inv.mass == pytest.approx([L / 2, 0, 0], abs=1e-9)
    assert inv.J0[2, 2] == pytest.approx(m * L**2 / 3 + 2000 * 1e-9 * L, rel=1e-9)   # + the section's rho I l
    assert stand_in.source["points"]["tip"] == pytest.approx([L, 0, 0])
    pre, names = pre_run_scene(sc)
    assert [b.source_type for b in pre.bodies] == ["rigid"] * 5 and set(names) == {"link1", "link2"}
    assert pre.effects.mode == "all" and len(pre.outputs) == 2 * 3   # omega_z, x, y per flexible body


HUB = """
name: fxj_hub
parameters: {Ts: 15.0, Os: 4.0}
planar: true
bodies:
  - name: hub
    rigid: {mass: 1.0, inertia: [0, 0, 1.0]}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed,
            value: "piecewise(t <= Ts, Os/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Os*(t - Ts/2))"}
  - name: beam
    beam: {length: 8.0, E: 6.8952e+10, rho: 2766.67, A: 7.2968e-5, I: 8.2189e-9, ends: clamped-free,
           planes: [y], modes: 3, geometric_stiffening: true}
    joint: {type: fixed, parent: hub, at: origin}
  - name: wheel                       # a driven flywheel elsewhere, so that the pre-run has a state
    rigid: {mass: 1.0, inertia: [0, 0, 1.0]}
    joint: {type: revolute, parent: ground, at: [20, 0, 0], axis: [0, 0, 1], drive: force, value: "sin(t)"}
effects: auto
outputs:
  tip: {kind: deflection, body: beam, point: tip, component: y}
simulation: {t_end: 8.0, n_output: 81, integrator: idas, rtol: 1.0e-9, atol: 1.0e-11}
"""


def test_a_beam_on_a_prescribed_hub_gets_the_hubs_rate_from_the_pre_run():
    """The beam turns with the hub: max |omega| = theta'(t_end) and max |domega/dt| = theta''(Ts/2) = 2 Os/Ts of
    the spin-up law (closed forms), its origin on the axis does not move; the bounds are these times SAFETY, and
    the report and the progress lines say so. The softening and stiffening groups, which scale with Omega^2
    (no frame acceleration), are SAFETY^2 times those of the same beam as a one-body scene with that motion
    that vibrates freely (a jointed body's modes are counted as excited by its joints)."""
    lines = []
    prep = prepare(parse_scene(HUB, "."), None, lines.append)     # the session build cache
    Os, Ts, T = 4.0, 15.0, 8.0
    w_max = Os / Ts * (T - Ts / (2 * np.pi) * np.sin(2 * np.pi * T / Ts))
    mb, note = prep.scene.effects.body_motion("beam")
    assert mb.omega == pytest.approx(SAFETY * w_max, rel=1e-6)
    assert mb.omega_dot == pytest.approx(SAFETY * 2 * Os / Ts, rel=1e-4)
    assert mb.speed < 1e-9 and mb.accel < 1e-6
    assert note.startswith("from a rigid pre-run") and f"max |omega| = {w_max:.3g} rad/s" in note
    assert any(ln.startswith("effects auto: pre-run build") for ln in lines)
    assert any(ln.startswith("effects auto, body beam: bounds from a rigid pre-run") for ln in lines)
    rep = prep.body_effects["beam"]
    assert rep.to_dict()["motion"] == note and rep.lines()[0].startswith("(motion bounds)")
    assert prep.scene.effects.body_motion("wheel") is None and not prep.body_effects["wheel"].motion
    one = HUB.split("bodies:")[0] + """bodies:
  - beam: {length: 8.0, E: 6.8952e+10, rho: 2766.67, A: 7.2968e-5, I: 8.2189e-9, ends: clamped-free,
           planes: [y], modes: 3, geometric_stiffening: true}
    frame: attached
motion: {type: prescribed,
         angle: "piecewise(t <= Ts, Os/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Os*(t - Ts/2))"}
effects: auto
initial: {mode_rates: [1.0e-12]}
simulation: {t_end: 8.0}
"""
    ref = prepare(parse_scene(one, ".")).effects.to_dict()["effects"]
    got = rep.to_dict()["effects"]
    for e in ("centrifugal_softening", "geometric_stiffening"):
        assert got[e]["estimate"] == pytest.approx(SAFETY**2 * ref[e]["estimate"], rel=1e-4)
    # a jointed body's rigid rows are coupled to the joints: their effects stay
    assert {"rigid_coupling", "gyroscopic", "inertia_variation"} <= set(rep.kept)


def test_a_failed_pre_run_keeps_every_estimated_effect(monkeypatch):
    """Without the pre-run's bounds nothing is dropped by an estimate; the report says why."""
    import symflex.pipeline as pl
    from symflex.codegen import BuildError

    def fail(*a, **k):
        raise BuildError("no compiler today")
    monkeypatch.setattr(pl, "build", fail)
    rep = prepare(parse_scene(HUB, ".")).body_effects["beam"]
    assert rep.motion.startswith("not bounded: the rigid pre-run failed (BuildError: no compiler today")
    assert rep.status("centrifugal_softening") == "kept" and rep.status("geometric_stiffening") == "kept"
    assert all(d.estimate is None or not np.isfinite(d.estimate) for d in rep.decisions if d.status == "kept")


# ---------------------------------------------------------------------------
# against the full model (slow: four to six builds)
# ---------------------------------------------------------------------------
ARM = (EX / "two_link_arm.yaml").read_text().replace(
    'default: "piecewise(t < 0.5, 0.2, t < 1.0, -0.2, 0)"', 'default: "piecewise(t < 0.5, T, t < 1.0, -T, 0)"'
).replace("planar: true", "planar: true\nparameters: {T: 0.2}")
CRANK = (EX / "flexible_slider_crank.yaml").read_text()
SKIP = {"constraint_drift"}   # the loop residual: a numerical error of size rtol, not a response of the model


def _errors(text: str, params: dict, cache: Path):
    """(auto's per-body reports, max |y_auto - y_all| / range(y_all) for every named output)."""
    out = {}
    for mode in ("all", "auto"):
        sc = parse_scene(text + f"\neffects: {mode}\n", EX)
        sc = replace(sc, parameters=dict(sc.parameters, **params))
        prep = prepare(sc, cache)
        out[mode] = (prep, simulate_scene(prep, build(prep, cache)))
    full, auto = out["all"][1], out["auto"][1]
    err = {}
    for nm in full.layout.y:
        if nm not in SKIP:
            y = full.output(nm)
            err[nm] = float(np.abs(auto.output(nm) - y).max() / (y.max() - y.min()))
    return out["auto"][0].body_effects, err


def _flexible(reps):
    return {n: r for n, r in reps.items() if r.motion}


@pytest.mark.slow
@pytest.mark.parametrize("text, nominal, slow, bodies", [
    (ARM, {"T": 0.2}, {"T": 0.002}, {"link1", "link2"}),
    (CRANK, {"omega": 150.0}, {"omega": 15.0}, {"rod"}),
], ids=["two_link_arm", "slider_crank"])
def test_auto_keeps_what_the_full_model_needs(text, nominal, slow, bodies, _build_cache):
    """The named outputs of ``auto`` stay within the tolerance of the full model's, relative to their range,
    on the scene and on a slow variant (100x smaller torque, a tenth of the crank speed), where every
    flexible body drops at least one effect by its estimate (not only exact zeros)."""
    for params in (nominal, slow):
        reps, err = _errors(text, params, _build_cache)
        assert set(_flexible(reps)) == bodies
        assert max(err.values()) < TOL, (params, err)
        if params is slow:
            for name, rep in _flexible(reps).items():
                by_estimate = [d for d in rep.decisions if d.status == "dropped" and d.estimate is not None]
                assert by_estimate, (name, rep.lines())
                assert all(d.estimate < TOL for d in by_estimate)
