"""The paper's Example 1 (two masses and a spring, spinning in the plane) against an
independent two-particle simulation in inertial Cartesian coordinates.

symflex only provides the scene's generalized initial state and the body's material
points (undeformed positions and mode vectors); the conversion to particle
positions/velocities and the reference integration are written here.

Why omega_z is comparable with the particles' line: the body has one mode whose
vectors at both particles lie along the body x axis (the line between them), in every
frame used here (attached: origin at particle a; centroidal and Buckens: origin at the
centre of mass; the free-free mode carries no rigid part, so Buckens changes nothing
but the origin). So the line between the particles stays along body x and its
inertial angular velocity (d x d')_z / |d|^2 equals the frame's omega_z.
"""

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from symflex.run import run_scene
from symflex.scene import parse_scene

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "two_mass.yaml"
M1, M2, K, L0 = 1.0, 2.0, 400.0, 1.0
T_END = 20.0      # > 15 turns at 4.3..6 rad/s
N_OUT = 2001
RTOL_REL = 1e-6   # symflex runs at rtol 1e-10, atol 1e-12


def scene_text(frame):
    text = EXAMPLE.read_text()
    assert "frame: buckens" in text
    text = text.replace("frame: buckens", f"frame: {frame}")
    text = re.sub(r"simulation:.*", "", text, flags=re.S)
    return text + (f"simulation:\n  t_end: {T_END}\n  n_output: {N_OUT}\n  integrator: idas\n"
                   "  rtol: 1.0e-10\n  atol: 1.0e-12\n  max_num_steps: 1000000\n")


_RUNS = {}


def symflex_run(frame):
    if frame not in _RUNS:
        scene = parse_scene(scene_text(frame), EXAMPLE.parent, default_name="two_mass")
        assert scene.body.source["masses"] == [M1, M2]
        assert scene.body.source["springs"] == [(0, 1, K)]
        _RUNS[frame] = run_scene(scene, out=None)
    return _RUNS[frame]


def rot(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s], [s, c]])


def particle_initial_state(run):
    """Inertial positions and velocities of a and b from symflex's generalized initial state.

    p = R + A (r + u), p' = A (v + omega x (r + u) + u'), planar (omega = omega_z e_z).
    """
    res = run.result
    x0 = dict(zip(res.layout.x, res.x[0]))
    assert res.layout.x == ("R_x", "R_y", "theta", "eta_1", "v_x", "v_y", "omega_z", "etadot_1")
    R = np.array([x0["R_x"], x0["R_y"]])
    A = rot(x0["theta"])
    v = np.array([x0["v_x"], x0["v_y"]])
    om = x0["omega_z"]
    pos, vel = [], []
    for name in ("a", "b"):
        pt = run.prepared.body.points[name]
        assert pt.modes.shape == (1, 3) and pt.position[2] == 0 and pt.modes[0, 2] == 0
        rho = pt.position[:2] + pt.modes[0, :2] * x0["eta_1"]
        rho_dot = pt.modes[0, :2] * x0["etadot_1"]
        pos.append(R + A @ rho)
        vel.append(A @ (v + om * np.array([-rho[1], rho[0]]) + rho_dot))
    return np.array(pos), np.array(vel)


def particle_rhs(t, y):
    p1, p2, v1, v2 = y[0:2], y[2:4], y[4:6], y[6:8]
    d = p2 - p1
    ld = np.linalg.norm(d)
    f = K * (ld - L0) * d / ld          # force on particle 1 (towards 2 when stretched)
    return np.r_[v1, v2, f / M1, -f / M2]


def particle_outputs(y):
    p1, p2, v1, v2 = y[:, 0:2], y[:, 2:4], y[:, 4:6], y[:, 6:8]
    d, dd = p2 - p1, v2 - v1
    ld = np.linalg.norm(d, axis=1)
    cross = lambda a, b: a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]  # noqa: E731
    return {
        "stretch": ld - L0,
        "omega_z": cross(d, dd) / ld**2,
        "energy": 0.5 * M1 * (v1**2).sum(1) + 0.5 * M2 * (v2**2).sum(1) + 0.5 * K * (ld - L0) ** 2,
        "angular_momentum_z": M1 * cross(p1, v1) + M2 * cross(p2, v2),
    }


_REFS = {}


def reference(frame):
    if frame not in _REFS:
        run = symflex_run(frame)
        pos, vel = particle_initial_state(run)
        y0 = np.r_[pos.ravel(), vel.ravel()]
        t = run.result.t
        sol = solve_ivp(particle_rhs, (t[0], t[-1]), y0, method="DOP853", t_eval=t, rtol=1e-12, atol=1e-14)
        assert sol.success
        _REFS[frame] = (sol, particle_outputs(sol.y.T))
    return _REFS[frame]


FRAMES = ("buckens", "attached", "centroidal")


@pytest.mark.parametrize("frame", FRAMES)
def test_initial_state_is_the_scene_and_undeformed_length_is_L0(frame):
    run = symflex_run(frame)
    body = run.prepared.body
    ra, rb = body.points["a"].position, body.points["b"].position
    assert np.linalg.norm(rb - ra) == pytest.approx(L0, rel=1e-14)
    x0 = dict(zip(run.result.layout.x, run.result.x[0]))
    assert (x0["eta_1"], x0["omega_z"], x0["v_x"], x0["v_y"]) == (0.02, 6.0, 0.1, 0.0)
    pos, vel = particle_initial_state(run)
    # the mode stretches the spring: initial stretch = (u_b - u_a) . e_ab * eta
    e = (rb - ra) / L0
    s0 = (body.points["b"].modes[0] - body.points["a"].modes[0]) @ e * 0.02
    assert np.linalg.norm(pos[1] - pos[0]) - L0 == pytest.approx(s0, rel=1e-12)
    assert abs(s0) > 0.01


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("name", ["stretch", "omega_z", "energy", "angular_momentum_z"])
def test_outputs_match_two_particle_simulation(frame, name):
    run = symflex_run(frame)
    sol, ref = reference(frame)
    y = run.result.output(name)
    yr = ref[name]
    scale = np.abs(yr).max()
    err = np.abs(y - yr).max() / scale
    assert err <= RTOL_REL, f"{name} ({frame}): max |symflex - particles| / max|ref| = {err:.3g}"
    # the comparison is not vacuous: the quantities vary or are large
    if name in ("stretch", "omega_z"):
        assert np.ptp(yr) > 0.2 * scale


def test_reference_conserves_and_spins_many_turns():
    sol, ref = reference("buckens")
    for q in ("energy", "angular_momentum_z"):
        assert np.ptp(ref[q]) <= 1e-10 * np.abs(ref[q]).max()
    # turns of the particle line, from the unwrapped inertial angle of d
    d = sol.y[2:4] - sol.y[0:2]
    turns = np.unwrap(np.arctan2(d[1], d[0]))
    assert (turns[-1] - turns[0]) / (2 * np.pi) > 15
    # centre of mass moves uniformly: dynamics are not trivially stationary
    cm = (M1 * sol.y[0:2] + M2 * sol.y[2:4]) / (M1 + M2)
    vcm = (cm[:, -1] - cm[:, 0]) / (sol.t[-1] - sol.t[0])
    v0 = (M1 * sol.y[4:6, 0] + M2 * sol.y[6:8, 0]) / (M1 + M2)
    np.testing.assert_allclose(vcm, v0, atol=1e-10)


def test_stretch_and_spin_are_frame_independent():
    ref = symflex_run("buckens").result
    for frame in ("attached", "centroidal"):
        res = symflex_run(frame).result
        for name in ("stretch", "omega_z"):
            a, b = res.output(name), ref.output(name)
            err = np.abs(a - b).max() / np.abs(b).max()
            assert err <= RTOL_REL, f"{name}: {frame} vs buckens: {err:.3g}"


def test_buckens_frame_origin_follows_the_centre_of_mass():
    run = symflex_run("buckens")
    sol, _ = reference("buckens")
    cm = (M1 * sol.y[0:2] + M2 * sol.y[2:4]) / (M1 + M2)
    R = np.array([run.result.state("R_x"), run.result.state("R_y")])
    err = np.abs(R - cm).max()
    assert err <= 1e-6 * np.abs(cm).max()
