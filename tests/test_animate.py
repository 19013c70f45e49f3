"""``symflex animate`` and the pictures of ``symflex modes``.

References, none computed by the code under test:
* two masses on a spring, free in the plane: no external force, so the mass-weighted centroid of
  the drawn masses moves on a straight line at constant speed (linear momentum); the spring's mode
  is along the line a-b, so the drawn distance at magnification m is L0 + m x elongation, and with
  the masses 1 and 2 kg held at their centroid the larger displacement is 2/3 of the elongation;
* a clamped beam on a revolute joint carrying a rigid body at its tip: the body is drawn where the
  compiled model puts it (its ``position`` outputs, a second formulation in the generated C), and
  stays on the magnified tip at any magnification;
* a uniform cantilever at rest: its lowest mode's shape is the closed-form first cantilever mode
  (mid-span to tip ratio), and for a hub turning at ``angle: lambda*t`` the rotation rate is lambda,
  so the engine-order lines are n lambda (omega_bar = omega sqrt(rho A L^4 / EI) = omega).
"""

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

from symflex.animate import ffmpeg_path, frame_rows, run_animate
from symflex.pipeline import build, prepare
from symflex.run import simulate_scene
from symflex.scene import load_scene
from symflex.shapes import Kinematics, default_magnification

ROOT = Path(__file__).resolve().parent.parent


def _scene(tmp_path, name, data):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_scene(path)


@pytest.fixture(scope="module")
def two_mass(tmp_path_factory):
    """The bundled two masses, slower and smaller (a deflection to magnify), 1 s, with position outputs."""
    data = yaml.safe_load((ROOT / "examples" / "two_mass.yaml").read_text())
    data["name"] = "two_mass_animate"
    data["initial"] = {"angular_velocity": [0, 0, 1.0], "velocity": [0.1, 0.05, 0.0], "modes": [0.002]}
    data["outputs"] = {"stretch": {"kind": "elongation", "points": ["a", "b"]},
                       "b_x": {"kind": "position", "point": "b", "component": "x"},
                       "b_y": {"kind": "position", "point": "b", "component": "y"}}
    data["simulation"] = {"t_end": 1.0, "n_output": 41, "integrator": "idas", "rtol": 1e-10, "atol": 1e-12}
    scene = _scene(tmp_path_factory.mktemp("two_mass"), "two_mass_animate", data)
    prep = prepare(scene)
    b = build(prep)
    return scene, prep, simulate_scene(prep, b), Kinematics(prep)


def test_points_follow_the_model_and_momentum(two_mass):
    scene, prep, res, kin = two_mass
    kin.check_layout(res.layout.x)
    xy = kin.positions(res.t, res.x, kin.parameters())["dumbbell"]
    a, b = xy[:, 0], xy[:, 1]                       # nodes in the order of the scene's names [a, b]
    assert np.abs(b[:, 0] - res.output("b_x")).max() < 1e-12
    assert np.abs(b[:, 1] - res.output("b_y")).max() < 1e-12
    c = (1.0 * a + 2.0 * b) / 3.0
    fit = np.polynomial.polynomial.polyfit(res.t, c[:, :2], 1)
    resid = c[:, :2] - np.polynomial.polynomial.polyval(res.t, fit).T
    assert np.abs(resid).max() < 1e-9
    assert np.abs(c[:, 2]).max() == 0.0


def test_magnification(two_mass):
    scene, prep, res, kin = two_mass
    stretch = res.output("stretch")
    for m in (1.0, 7.0, 100.0):    # (m |stretch| < 1: the masses do not cross)
        xy = kin.positions(res.t, res.x, kin.parameters(), magnify=m)["dumbbell"]
        dist = np.linalg.norm(xy[:, 1] - xy[:, 0], axis=1)
        assert np.abs(dist - (1.0 + m * stretch)).max() < 1e-12 * m
    ratio, body, d, size = kin.largest_deflection(res.x)
    assert body == "dumbbell" and size == pytest.approx(1.0, abs=1e-14)
    assert d == pytest.approx(2.0 / 3.0 * np.abs(stretch).max(), rel=1e-9)
    m = default_magnification(ratio)
    assert 0.095 <= m * ratio <= 0.105 and m > 10
    assert default_magnification(0.3) == 1.0 and default_magnification(0.0) == 1.0


def _frames_gif(path):
    from PIL import Image
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")).copy())
        return out, im.size


def _frames_mp4(path):
    iio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    with iio.get_reader(path, "ffmpeg") as r:
        frames = [np.asarray(f) for f in r]
    return frames, (frames[0].shape[1], frames[0].shape[0])


@pytest.mark.parametrize("fmt", ["gif", "mp4"])
def test_video(two_mass, tmp_path, fmt):
    if fmt == "mp4" and ffmpeg_path() is None:
        pytest.skip("no ffmpeg (Debian's ffmpeg or pip install imageio-ffmpeg)")
    scene = two_mass[0]
    r = run_animate(scene, tmp_path / "out", frames=6, fps=5, size=(160, 120), fmt=fmt)
    assert r["file"] == tmp_path / "out" / f"animation.{fmt}" and r["format"] == fmt and r["frames"] == 6
    assert r["default_magnify"] and 0.095 <= r["magnify"] * r["deflection"][0] <= 0.105
    frames, size = (_frames_gif if fmt == "gif" else _frames_mp4)(r["file"])
    assert len(frames) == 6 and size == (160, 120)
    assert all(f.shape == (120, 160, 3) for f in frames)
    diff = [np.mean(np.any(frames[k] != frames[0], axis=2)) for k in range(1, 6)]
    assert min(diff) > 1e-3, diff          # every frame differs from the first (bodies and clock move)
    assert not any(p.name.startswith(".") for p in (tmp_path / "out").iterdir())


def test_options_are_checked(two_mass, tmp_path):
    scene = two_mass[0]
    for kw, key in ((dict(magnify=-1.0), "--magnify"), (dict(frames=1), "--frames"), (dict(fps=0.0), "--fps"),
                    (dict(size=(161, 120)), "--size"), (dict(fmt="avi"), "--format")):
        with pytest.raises(ValueError, match=key):
            run_animate(scene, tmp_path / "bad", **kw)
    assert not (tmp_path / "bad").exists()
    assert list(frame_rows(41, 6)) == [0, 8, 16, 24, 32, 40] and list(frame_rows(3, 10)) == [0, 1, 2]


def test_jointed_chain_stays_connected(tmp_path):
    data = {"name": "animate_arm", "planar": True, "bodies": [
        {"name": "link", "beam": {"length": 1.0, "E": 1.0e9, "rho": 2000, "A": 1.0e-4, "I": 1.0e-9,
                                  "ends": "clamped-free", "planes": ["y"], "modes": 1},
         "joint": {"type": "revolute", "parent": "ground", "axis": [0, 0, 1], "u0": 2.0}, "initial_modes": [0.02]},
        {"name": "payload", "rigid": {"mass": 0.1, "inertia": [0, 0, 1.0e-4]},
         "joint": {"type": "fixed", "parent": "link", "at": "tip"}}],
        "outputs": {"tip_x": {"kind": "position", "body": "payload", "point": "origin", "component": "x"},
                    "tip_y": {"kind": "position", "body": "payload", "point": "origin", "component": "y"}},
        "simulation": {"t_end": 1.0, "n_output": 21}}
    scene = _scene(tmp_path, "animate_arm", data)
    prep = prepare(scene)
    res = simulate_scene(prep, build(prep))
    kin = Kinematics(prep)
    tip = int(np.argmax(kin.drawings["link"].points[:, 0]))
    for m in (1.0, 30.0):
        pos = kin.positions(res.t, res.x, kin.parameters(), magnify=m)
        assert np.abs(pos["link"][:, tip] - pos["payload"][:, 0]).max() < 1e-12
        if m == 1.0:
            assert np.abs(pos["payload"][:, 0, 0] - res.output("tip_x")).max() < 1e-12
            assert np.abs(pos["payload"][:, 0, 1] - res.output("tip_y")).max() < 1e-12
        else:
            assert np.abs(pos["payload"][:, 0, :2] - np.c_[res.output("tip_x"), res.output("tip_y")]).max() > 1e-3


def test_mode_shapes_and_engine_orders(tmp_path):
    from PIL import Image

    from symflex.linearize import run_modes
    data = yaml.safe_load((ROOT / "examples" / "rotating_cantilever_campbell.yaml").read_text())
    data["name"] = "campbell_pictures"
    data["parameters"] = {"lambda": 0.0}
    data["bodies"][0]["beam"].update(modes=2, geometric_stiffening=False)   # (cheaper; at rest it changes nothing)
    data["analysis"]["sweep"] = {"parameter": "lambda", "values": [0.0, 3.0, 7.5]}
    scene = _scene(tmp_path, "campbell_pictures", data)
    r = run_modes(scene, tmp_path / "out")
    with Image.open(r["files"]["modes_png"]) as im:
        assert im.format == "PNG" and im.size[0] > 300
    assert r["files"]["campbell_png"].exists()
    # the lowest mode at rest: the cantilever's first mode, whose mid-span / tip ratio is closed form
    b1 = brentq(lambda b: np.cos(b) + 1.0 / np.cosh(b), 1.5, 2.5)
    s = (np.cosh(b1) + np.cos(b1)) / (np.sinh(b1) + np.sin(b1))
    phi = lambda x: np.cosh(b1 * x) - np.cos(b1 * x) - s * (np.sinh(b1 * x) - np.sin(b1 * x))  # noqa: E731
    f, zeta, shape = r["mode_shapes"][0]
    assert f == pytest.approx(b1 ** 2 / (2 * np.pi), rel=1e-6)
    from symflex.plots import mode_configurations
    prep = prepare(scene)
    kin = Kinematics(prep)
    base, moved, _ = mode_configurations(kin, 1.0, r["modes"].state, shape)
    dr = kin.drawings["blade"]
    w = (moved["blade"] - base["blade"])[:, 2]                   # flapwise: z
    x = dr.points[:, 0]
    mid, tip = int(np.argmin(np.abs(x - 0.5))), int(np.argmax(x))
    assert x[mid] == pytest.approx(0.5) and x[tip] == pytest.approx(1.0)
    assert w[mid] / w[tip] == pytest.approx(phi(0.5) / phi(1.0), rel=1e-5)
    assert np.abs(base["blade"][:, 2]).max() < 1e-14            # at rest: the equilibrium is straight
    assert r["rotation_rates"] == pytest.approx([0.0, 3.0, 7.5], abs=1e-12)
    for n, y in r["engine_orders"].items():
        assert y == pytest.approx(n * np.array([0.0, 3.0, 7.5]), abs=1e-12)
