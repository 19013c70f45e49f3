"""The initial state carried between frames through the material points (symflex.frame_map).

A lumped body with every mode kept: each frame's model, started from the state mapped from one source
state, moves the particles as the source does. The frames' linear models differ by terms of second order in
the deformation (tests/test_frames.py), u^2 / l (1 + omega t); with particle deformations of a few 1e-6 m
that is below 1e-9 m, so the motions must agree to 1e-9 m, while reusing the source's modal coordinates in
the other frames' modes (what the benchmark did before) moves them by about the deformation itself.
"""

import numpy as np
import pytest

from symflex.frame_map import map_state
from symflex.pipeline import build, parameter_vector, prepare
from symflex.run import load_model, simulate_scene
from symflex.scene import parse_scene

SCENE = """
name: quad_map_{frame}
bodies:
  - name: quad
    lumped:
      masses: [1.0, 1.5, 0.8, 1.2]
      positions: [[0.1, 0.0], [1.0, 0.1], [1.1, 0.9], [0.0, 1.0]]
      names: [a, b, c, d]
      springs: [[a, b, 300], [b, c, 250], [c, d, 320], [d, a, 280], [a, c, 150], [b, d, 170]]
      {extra}
    frame: {frame}
planar: true
initial: {{position: [0.3, -0.2, 0], velocity: [0.2, -0.1, 0], angular_velocity: [0, 0, {spin}],
          modes: {modes}, mode_rates: {rates}}}
outputs:
{outputs}
simulation: {{t_end: 2.0, n_output: 21, integrator: idas, rtol: 1.0e-11, atol: 1.0e-14}}
"""
FRAMES = {"attached": "clamps: {a: xy, b: y}", "centroidal": "clamps: {a: xy, b: y}", "buckens": "",
          "tisserand": "", "free_modes": ""}


def _model(frame, amp, spin=1e-3, extra="", n=5):
    outs = "\n".join(f"  {p}_{a}: {{kind: position, point: {p}, component: {a}}}" for p in "abcd" for a in "xy")
    modes = [amp * c for c in (1.0, -0.7, 0.5, 0.3, -0.4)[:n]]
    rates = [amp * c for c in (3.0, 2.0, -4.0, 1.0, 5.0)[:n]]
    opts = "\n      ".join(s for s in (FRAMES[frame], extra) if s)
    prep = prepare(parse_scene(SCENE.format(frame=frame, extra=opts, outputs=outs, spin=spin, modes=modes,
                                            rates=rates), "."))
    b = build(prep)
    return prep, b, load_model(b)


def _project(prep, model):
    if not prep.structure.constraint_axes:
        return None
    p = parameter_vector(prep, model.layout)
    f = model.function("tisserand_project")
    return lambda x: np.array(f(0.0, x, p, model.u_or_default(0.0, p))).ravel()


def _mapped_runs(amp, spin=1e-3):
    src = _model("attached", amp, spin)
    ref = simulate_scene(src[0], src[1])
    x_src = ref.x[0]
    out = {}
    for fr in FRAMES:
        dst = _model(fr, amp, spin)
        ms = map_state(src[0], src[2].layout, x_src, dst[0], dst[2].layout, _project(dst[0], dst[2]))
        out[fr] = (ms, simulate_scene(dst[0], dst[1], x0=ms.x0), simulate_scene(dst[0], dst[1]))
    return ref, out


@pytest.mark.slow    # ~30 s: five frames at rtol 1e-11
def test_every_frame_moves_the_particles_alike_from_the_mapped_state():
    ref, runs = _mapped_runs(3e-6)
    for fr, (ms, res, own) in runs.items():
        assert ms.position_residual < 1e-12 and ms.velocity_residual < 1e-12 * ms.velocity_scale, fr
        err = np.abs(res.y - ref.y).max()
        assert err < 1e-9, (fr, err)
        if fr not in ("attached", "centroidal"):   # the same initial.modes read in other modes: another motion
            assert np.abs(own.y - ref.y).max() > 1e-7, fr


@pytest.mark.slow
def test_a_change_of_elastic_coordinates_agrees_at_any_amplitude():
    """free_modes is buckens with recombined elastic coordinates: one model, so mapped states agree to the
    integration error even with deformations of 1e-2 m and a fast spin (where frames differ by ~1e-4 m)."""
    ref, runs = _mapped_runs(1e-2, spin=0.4)
    d = np.abs(runs["free_modes"][1].y - runs["buckens"][1].y).max()
    assert d < 1e-8, d
    assert np.abs(runs["attached"][1].y[0] - ref.y[0]).max() < 1e-12     # the same particles at t = 0


def test_a_truncated_basis_reports_what_it_misses():
    src = _model("attached", 1e-3)
    x_src = simulate_scene(src[0], src[1]).x[0]
    dst = _model("buckens", 1e-3, extra="modes: 2", n=2)
    ms = map_state(src[0], src[2].layout, x_src, dst[0], dst[2].layout)
    assert dst[0].structure.n_modes == 2
    # 5 modal coordinates of size ~1e-3 cannot all be carried by 2 modes
    assert ms.position_residual > 1e-5 and ms.velocity_residual > 1e-5
    with pytest.raises(ValueError, match="one free root body"):
        from dataclasses import replace
        from symflex.scene_types import Motion
        map_state(replace(src[0], scene=replace(src[0].scene, motion=Motion("prescribed"))), src[2].layout,
                  x_src, dst[0], dst[2].layout)
