"""Named effects (docs/effects.md): each switched off changes a scene that needs it, and ``auto``
drops it where it is zero or negligible without changing the result beyond the tolerance.

Every claim is checked on simulated outputs against the full model (``effects: all``) or against an
independent construction (the spin-up beam without second-order shapes).
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from symflex.effects import EFFECTS, EffectsSpec
from symflex.pipeline import build, derive, prepare
from symflex.run import simulate_scene
from symflex.scene import load_scene, parse_scene
from symflex.validate import SceneError

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
TOL = 0.02     # the default effects_tolerance

BEAM = "{length: 1.0, E: 7.0e10, rho: 2700.0, A: 1.0e-4, I: 8.0e-10, ends: clamped-free"
SPINUP = "piecewise(t <= Ts, Os/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Os*(t - Ts/2))"
SCENES = {
    # a clamped beam on a shaker: translation along y, no rotation (omega_1 = 50.6 rad/s)
    "shaker": f"""
name: fx_shaker
parameters: {{a: 0.01, w: 30.0}}
bodies:
  - beam: {BEAM}, modes: 2, axial_modes: 1}}
    frame: attached
planar: true
motion: {{type: prescribed, position: [0, "a*sin(w*t)", 0]}}
outputs:
  tip_y: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 0.5, n_output: 101}}
""",
    # spun up to 20 rad/s: centrifugal load on the axial mode, Coriolis coupling with bending
    "spin_axial": f"""
name: fx_spin_axial
parameters: {{Os: 20.0, Ts: 0.5}}
bodies:
  - beam: {BEAM}, modes: 1, axial_modes: 1}}
    frame: attached
planar: true
motion: {{type: prescribed, angle: "{SPINUP}"}}
outputs:
  tip_x: {{kind: deflection, point: tip, component: x}}
  tip_y: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 1.0, n_output: 101}}
""",
    # 3-D: bending in y and z, constant-rate spin about z, a tip force along z
    "oop": f"""
name: fx_oop
bodies:
  - beam: {BEAM}, planes: [y, z], modes: 1}}
    frame: attached
motion: {{type: prescribed, angle: "10*t"}}
initial: {{modes: [0.001]}}
loads:
  - {{type: force, point: tip, value: [0, 0, "0.5*sin(40*t)"]}}
outputs:
  tip_y: {{kind: deflection, point: tip, component: y}}
  tip_z: {{kind: deflection, point: tip, component: z}}
simulation: {{t_end: 0.5, n_output: 101}}
""",
    # a free vibration of a damped cantilever at rest
    "damped": f"""
name: fx_damped
bodies:
  - beam: {BEAM}, modes: 1}}
    frame: attached
    damping_ratio: 0.02
planar: true
motion: {{type: prescribed}}
initial: {{modes: [0.01]}}
outputs:
  tip_y: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 1.0, n_output: 101}}
""",
    # a cantilever sagging under gravity
    "gravity": f"""
name: fx_gravity
bodies:
  - beam: {BEAM}, modes: 1}}
    frame: attached
planar: true
gravity: [0, -9.81, 0]
motion: {{type: prescribed}}
outputs:
  tip_y: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 0.5, n_output: 51}}
""",
    # a free beam tumbling in 3-D, one mode per plane (G couples the y and z modes)
    "tumble": """
name: fx_tumble
bodies:
  - beam: {length: 2.0, E: 7.0e10, rho: 2700.0, A: 1.0e-4, I: 8.0e-10, ends: free-free, planes: [y, z], modes: 1}
    frame: buckens
initial:
  angular_velocity: [3.0, 2.0, 3.0]
  modes: [0.002, -0.001]
outputs:
  tip_y: {kind: deflection, point: tip, component: y}
  tip_z: {kind: deflection, point: tip, component: z}
simulation: {t_end: 2.0, n_output: 201}
""",
}


def scene(key, effects=None, **changes):
    sc = load_scene(EX / f"{key}.yaml") if key in ("two_mass", "spin_up_beam") else parse_scene(SCENES[key], EX)
    if changes:
        sc = replace(sc, **changes)
    if effects == "auto":
        sc = replace(sc, effects=EffectsSpec("auto"))
    elif effects is not None:
        sc = replace(sc, effects=EffectsSpec("list", tuple(e for e in EFFECTS if e not in effects)))
    return sc


_RUNS = {}


def run(sc):
    key = (sc.name, repr(sc.effects), repr(sc.parameters), repr(sc.initial), repr(sc.loads), repr(sc.bodies))
    if key not in _RUNS:
        prep = prepare(sc)
        _RUNS[key] = (prep, simulate_scene(prep, build(prep)))
    return _RUNS[key]


def rel_change(a, b, output):
    ya, yb = a.output(output), b.output(output)
    return float(np.abs(ya - yb).max() / np.abs(ya).max())


# (effect, scene where switching it off matters, output)
MATTERS = [
    ("rigid_coupling", "spin_up_beam", "tip_deflection"),
    ("gyroscopic", "tumble", "tip_y"),
    ("inertia_variation", "two_mass", "stretch"),
    ("coriolis_coupling", "tumble", "tip_z"),
    ("centrifugal_softening", "two_mass", "stretch"),
    ("geometric_stiffening", "spin_up_beam", "tip_deflection"),
    ("gravity", "gravity", "tip_y"),
    ("damping", "damped", "tip_y"),
    ("axial_modes", "spin_axial", "tip_x"),
    ("out_of_plane", "oop", "tip_z"),
]


@pytest.mark.parametrize("effect,key,output", MATTERS, ids=[m[0] for m in MATTERS])
def test_switching_an_effect_off_changes_a_scene_that_needs_it(effect, key, output):
    _, full = run(scene(key))
    prep, off = run(scene(key, effects=(effect,)))
    assert prep.effects.status(effect) == "dropped"
    y = off.output(output)
    assert not np.all(np.isfinite(y)) or rel_change(full, off, output) > TOL


# (effect, scene where auto drops it, outputs that must not change)
NEGLIGIBLE = [
    ("rigid_coupling", "oop_unloaded", ("tip_y",)),
    ("gyroscopic", "shaker", ("tip_y",)),
    ("inertia_variation", "shaker", ("tip_y",)),
    ("coriolis_coupling", "shaker", ("tip_y",)),
    ("centrifugal_softening", "shaker", ("tip_y",)),
    ("geometric_stiffening", "slow_spin_up", ("tip_deflection", "hub_torque")),
    ("gravity", "damped", ("tip_y",)),
    ("damping", "lightly_damped", ("tip_y",)),
    ("axial_modes", "shaker", ("tip_y",)),
    ("out_of_plane", "oop_unloaded", ("tip_y",)),
]


def _negligible_scene(key):
    if key == "oop_unloaded":
        return scene("oop", loads=())
    if key == "slow_spin_up":   # a tenth of the first bending frequency (2.91 rad/s)
        sc = scene("spin_up_beam")
        return replace(sc, parameters=dict(sc.parameters, Os=0.291))
    if key == "lightly_damped":
        sc = scene("damped")
        return replace(sc, bodies=(replace(sc.body, damping_ratio=1e-5),))
    return scene(key)


@pytest.mark.parametrize("effect,key,outputs", NEGLIGIBLE, ids=[m[0] for m in NEGLIGIBLE])
def test_auto_drops_an_effect_without_changing_the_result(effect, key, outputs):
    sc = _negligible_scene(key)
    _, full = run(sc)
    prep, auto = run(replace(sc, effects=EffectsSpec("auto")))
    assert prep.effects.status(effect) == "dropped", prep.effects.lines()
    for out in outputs:
        assert rel_change(full, auto, out) < TOL, out


def test_spin_up_beam_auto_keeps_stiffening_a_tenth_of_the_speed_drops_it():
    sc = scene("spin_up_beam", effects="auto")
    rep = prepare(sc).effects
    assert rep.status("geometric_stiffening") == "kept" and rep.status("centrifugal_softening") == "kept"
    slow = prepare(replace(sc, parameters=dict(sc.parameters, Os=0.291))).effects
    assert slow.status("geometric_stiffening") == "dropped"
    assert 0.005 < slow.to_dict()["effects"]["geometric_stiffening"]["estimate"] < TOL


def test_auto_counts_the_phase_drift_of_a_free_vibration():
    """A small stiffness change r shifts a frequency by r/2, and a free vibration accumulates it over the run:
    the tumbling beam keeps centrifugal softening (estimate r omega t / 2 = 0.22), and dropping it indeed
    changes the tip deflection by that order (measured 0.31), not by r (1.4e-3)."""
    sc = scene("tumble", effects="auto")
    d = prepare(sc).effects.to_dict()["effects"]["centrifugal_softening"]
    assert d["status"] == "kept" and d["estimate"] > TOL
    _, full = run(scene("tumble"))
    _, off = run(scene("tumble", effects=("centrifugal_softening",)))
    change = rel_change(full, off, "tip_y")
    assert change > TOL and d["estimate"] / 10 < change < 10 * d["estimate"]


def test_stiffening_off_is_the_beam_without_second_order_shapes():
    """An independent construction: the example whose beam has no second-order shapes at all."""
    prep, off = run(scene("spin_up_beam", effects=("geometric_stiffening",)))
    p2 = prepare(load_scene(EX / "spin_up_beam_unstiffened.yaml"))
    ref = simulate_scene(p2, build(p2))
    assert prep.structure.key() == p2.structure.key()
    np.testing.assert_allclose(off.output("tip_deflection"), ref.output("tip_deflection"), rtol=1e-12, atol=1e-15)


def test_exact_zeros_of_a_shaker_leave_the_result_unchanged_to_round_off():
    sc = scene("shaker")
    _, full = run(sc)
    prep, auto = run(replace(sc, effects=EffectsSpec("auto")))
    assert set(prep.effects.dropped) >= {"gyroscopic", "inertia_variation", "coriolis_coupling",
                                         "centrifugal_softening", "axial_modes", "gravity"}
    assert prep.structure.n_modes == 2           # the axial mode is gone
    assert rel_change(full, auto, "tip_y") < 1e-6

    def instructions(b):   # CasADi instructions of the compiled DAE residual
        return next(f["instructions"] for f in b.manifest["functions"] if f["key"] == "dae")
    assert instructions(build(prep)) < instructions(build(prepare(sc)))


EQUATION_EFFECTS = [("rigid_coupling", "spin_up_beam"), ("inertia_variation", "two_mass"),
                    ("gyroscopic", "tumble"), ("coriolis_coupling", "tumble"),
                    ("geometric_stiffening", "spin_up_beam"), ("centrifugal_softening", "two_mass")]


@pytest.mark.parametrize("effect,key", EQUATION_EFFECTS, ids=[e for e, _ in EQUATION_EFFECTS])
def test_the_generated_equations_hold_only_the_chosen_terms(effect, key):
    """Fewer operations in the derived equations, and the dropped invariant entries are no parameters."""
    full, off = prepare(scene(key)), prepare(scene(key, effects=(effect,)))
    assert full.digest != off.digest
    ef, eo = derive(full)[full.structure], derive(off)[off.structure]
    assert eo.counts["forcing_ops"] < ef.counts["forcing_ops"]
    names, full_names = {nm for nm, _ in eo.params}, {nm for nm, _ in ef.params}
    # the invariant groups an effect removes (docs/effects.md, "switched off"); gyroscopic and
    # centrifugal_softening drop terms only, so every invariant stays a parameter
    group = {"rigid_coupling": ("S_", "alpha_"), "inertia_variation": ("J1_", "J2_"), "coriolis_coupling": ("G_",),
             "geometric_stiffening": ("S2_",), "gyroscopic": (), "centrifugal_softening": ()}[effect]
    gone = {nm for nm in full_names if nm.startswith(group)} if group else set()
    if group:
        assert gone and gone.isdisjoint(names)  # the full model has the group, the reduced one has none of it
        assert names <= full_names - gone       # (the geometric J2 entries go with S2 as well)
    else:
        assert names == full_names


def test_default_is_all_and_keeps_the_structure_key():
    sc = scene("two_mass")
    assert sc.effects == EffectsSpec()
    prep = prepare(sc)
    assert "drop" not in prep.structure.key() and "pruned" not in prep.structure.key()
    assert prep.effects.kept == ("gyroscopic", "inertia_variation", "centrifugal_softening")


def test_cli_run_prints_the_effect_decisions(tmp_path, capsys):
    from symflex.cli import main
    assert main(["run", str(EX / "spin_up_beam_slow.yaml"), "--out", str(tmp_path), "--no-plot", "-q"]) == 0
    out = capsys.readouterr().out
    assert "effects of body beam (auto, tolerance 0.02):" in out
    assert "geometric_stiffening   dropped" in out and "rigid_coupling         kept" in out
    import json
    s = json.loads((tmp_path / "summary.json").read_text())["effects"]
    assert "geometric_stiffening" in s["dropped"] and s["effects"]["geometric_stiffening"]["estimate"] < TOL


def test_summary_records_the_effects(tmp_path):
    from symflex.run import run_scene
    r = run_scene(scene("shaker", effects="auto"), tmp_path, plot=False)
    import json
    s = json.loads((tmp_path / "summary.json").read_text())["effects"]
    assert s["mode"] == "auto" and "axial_modes" in s["dropped"]
    assert s["effects"]["axial_modes"]["reason"].startswith("nothing drives")
    assert s["dropped_modes"] == [3]
    assert r.summary["effects"] == s


@pytest.mark.parametrize("text,msg", [
    ("effects: some", "effects: must be all, auto or a list"),
    ("effects: [gravity, warp]", "effects[1]: must be one of"),
    ("effects: [gravity, gravity]", "effects: repeated entries"),
    ("effects: 3", "effects: must be all, auto"),
    ("effects_tolerance: 0", "effects_tolerance: must be > 0"),
    ("effects_tolerance: 2", "effects_tolerance: must be <= 1"),
])
def test_bad_effects_keys(text, msg):
    with pytest.raises(SceneError, match=msg.replace("[", r"\[")):
        parse_scene(SCENES["damped"] + text + "\n", EX)


def test_effects_list_and_single_name():
    sc = parse_scene(SCENES["damped"] + "effects: [damping, gravity]\neffects_tolerance: 0.1\n", EX)
    assert sc.effects == EffectsSpec("list", ("gravity", "damping"), 0.1)
    assert parse_scene(SCENES["damped"] + "effects: damping\n", EX).effects.names == ("damping",)


def test_jointed_scenes_take_all_a_list_or_auto():
    """auto on jointed bodies: tests/test_effects_jointed.py."""
    text = (EX / "two_link_arm.yaml").read_text()
    assert parse_scene(text + "\neffects: auto\n", EX).effects.mode == "auto"
    assert parse_scene(text + "\neffects: all\n", EX).effects.mode == "all"
    assert parse_scene(text + "\neffects: [rigid_coupling, gyroscopic]\n", EX).effects.mode == "list"


JOINTED_SPINUP = """
name: spin_jointed_{tag}
parameters: {{Ts: 15.0, Os: 4.0}}
planar: true
bodies:
  - name: hub
    rigid: {{mass: 1.0, inertia: [0, 0, 1.0]}}
    joint: {{type: revolute, parent: ground, axis: [0, 0, 1], drive: prescribed,
            value: "piecewise(t <= Ts, Os/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Os*(t - Ts/2))"}}
  - name: beam
    beam: {{length: 8.0, E: 6.8952e+10, rho: 2766.67, A: 7.2968e-5, I: 8.2189e-9, ends: clamped-free,
           planes: [y], modes: 3, geometric_stiffening: true}}
    joint: {{type: fixed, parent: hub, at: origin}}
{effects}
outputs:
  tip: {{kind: deflection, body: beam, point: tip, component: y}}
simulation: {{t_end: 8.0, n_output: 81, integrator: idas, rtol: 1.0e-9, atol: 1.0e-11}}
"""
ONE_BODY_SPINUP = """
name: spin_one_{tag}
parameters: {{Ts: 15.0, Os: 4.0}}
planar: true
bodies:
  - beam: {{length: 8.0, E: 6.8952e+10, rho: 2766.67, A: 7.2968e-5, I: 8.2189e-9, ends: clamped-free,
           planes: [y], modes: 3, geometric_stiffening: true}}
    frame: attached
motion: {{type: prescribed, angle: "piecewise(t <= Ts, Os/Ts*(t^2/2 + (Ts/(2*pi))^2*(cos(2*pi*t/Ts) - 1)), Os*(t - Ts/2))"}}
{effects}
outputs:
  tip: {{kind: deflection, point: tip, component: y}}
simulation: {{t_end: 8.0, n_output: 81, integrator: idas, rtol: 1.0e-9, atol: 1.0e-11}}
"""


def test_an_effect_list_on_jointed_bodies_matches_the_one_body_scene():
    """A list without inertia_variation, applied to a beam on a prescribed hub joint, gives the one-body
    scene's result with the same list (a second formulation), and differs from the full model."""
    lst = "effects: [rigid_coupling, gyroscopic, coriolis_coupling, centrifugal_softening, geometric_stiffening]"

    def tip(template, tag, effects):
        prep = prepare(parse_scene(template.format(tag=tag, effects=effects), "."))
        return prep, simulate_scene(prep, build(prep)).output("tip")
    prep_j, tj = tip(JOINTED_SPINUP, "list", lst)
    _, t1 = tip(ONE_BODY_SPINUP, "list", lst)
    _, tfull = tip(JOINTED_SPINUP, "all", "")
    peak = np.abs(tfull).max()
    assert np.abs(tj - t1).max() < 1e-7 * peak
    assert np.abs(tj - tfull).max() > 1e-3 * peak
    assert prep_j.body_effects["beam"].off("inertia_variation")
    assert prep_j.body_effects["beam"].status("gravity") == "absent"


def test_a_dropped_mode_with_an_initial_value_is_an_error():
    sc = scene("oop", effects=("out_of_plane",), initial=replace(scene("oop").initial, modes=(0.001, 0.001)))
    with pytest.raises(SceneError, match=r"initial.modes\[1\]: mode 2 is dropped"):
        prepare(sc)
