"""``symflex animate``: a video of the bodies in motion, deformations magnified.

The scene is simulated as by ``symflex run`` (same build, same output grid); the video's frames
are rows of that grid, evenly spaced. Each frame draws every body from its material points
(:mod:`symflex.shapes`): the frame poses come from the assembly's kinematic pass, the
deformation from the mode shapes at the modal coordinates times the magnification. The default
magnification shows the largest first-order deflection of a flexible body along the run as
about 10 % of that body's size (never below 1). Planar scenes are drawn in the xy plane, 3-D
scenes in an orthographic oblique view.

The video is an MP4 (H.264) when an ffmpeg is found (on PATH, e.g. Debian's ``ffmpeg``, or the
one ``imageio-ffmpeg`` ships: ``pip install -e '.[video]'``), else an animated GIF written with
Pillow (which matplotlib brings). It is written under a temporary name and renamed into place.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
from pathlib import Path

import numpy as np

from .codegen import atomic_output
from .shapes import Kinematics, default_magnification, projection

log = logging.getLogger(__name__)

FORMATS = ("auto", "mp4", "gif")
TARGET = 0.1     # the default magnification shows the largest deflection as this fraction of the body's size


def ffmpeg_path() -> str | None:
    """An ffmpeg executable: matplotlib's setting or PATH first, then imageio-ffmpeg's; None without."""
    import matplotlib
    found = shutil.which(matplotlib.rcParams["animation.ffmpeg_path"])
    if found:
        return found
    try:
        import imageio_ffmpeg
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return None
    return exe if exe and os.access(exe, os.X_OK) else None


def video_format(fmt: str = "auto") -> tuple[str, str | None]:
    """(format, ffmpeg path): ``auto`` is mp4 with an ffmpeg, gif without.

    Raises
    ------
    ValueError
        For an unknown format, or mp4 without an ffmpeg.
    """
    if fmt not in FORMATS:
        raise ValueError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    exe = ffmpeg_path() if fmt != "gif" else None
    if fmt == "mp4" and exe is None:
        raise ValueError("--format mp4: no ffmpeg found (install Debian's ffmpeg, apt-get install ffmpeg, or "
                         "pip install -e '.[video]' for imageio-ffmpeg); --format gif needs neither")
    return ("mp4", exe) if exe is not None else ("gif", None)


def _check(name: str, value, ok: bool, expected: str):
    if not ok:
        raise ValueError(f"--{name}: expected {expected}, got {value!r}")


def check_options(magnify, frames, fps, size) -> None:
    """Raise ValueError naming the option for an impossible magnification, frame count, rate or size."""
    _check("magnify", magnify, magnify is None or isinstance(magnify, (int, float)) and math.isfinite(magnify)
           and magnify > 0, "a finite number > 0")
    _check("frames", frames, isinstance(frames, int) and 2 <= frames <= 10000, "a whole number in [2, 10000]")
    _check("fps", fps, isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= 240,
           "a number in (0, 240]")
    _check("size", size, len(size) == 2 and all(isinstance(v, int) and 16 <= v <= 4096 and v % 2 == 0
                                                for v in size), "WIDTHxHEIGHT, even whole numbers in [16, 4096]")


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> (640, 480); ValueError naming ``--size`` otherwise."""
    parts = str(text).lower().split("x")
    try:
        size = tuple(int(v) for v in parts)
    except ValueError:
        size = ()
    _check("size", text, len(size) == 2, "WIDTHxHEIGHT, e.g. 640x480")
    return size


def frame_rows(n_rows: int, frames: int) -> np.ndarray:
    """Indices of ``frames`` evenly spaced rows of an ``n_rows`` grid (all rows if there are fewer)."""
    return np.unique(np.round(np.linspace(0, n_rows - 1, min(frames, n_rows))).astype(int))


def _artists(ax, kin: Kinematics):
    from matplotlib.collections import LineCollection
    arts = {}
    colors = [f"C{k % 10}" for k in range(len(kin.names))]
    for name, color in zip(kin.names, colors):
        dr = kin.drawings[name]
        if dr.kind == "line":
            arts[name] = (ax.plot([], [], "-", color=color, lw=2.5, label=name)[0],)
        elif dr.kind == "nodes":
            lc = LineCollection([], colors=color, lw=1.2)
            ax.add_collection(lc)
            ms = 7 if len(dr.points) <= 50 else 3
            arts[name] = (ax.plot([], [], "o", color=color, ms=ms, label=name)[0], lc)
        else:
            arts[name] = (ax.plot([], [], "-", color=color, lw=1.5, label=name)[0],
                          ax.plot([], [], "s", color=color, ms=6)[0])
    return arts


def _update(arts, kin: Kinematics, xy: dict, k: int) -> None:
    for name, art in arts.items():
        dr, pts = kin.drawings[name], xy[name][k]
        if dr.kind == "line":
            art[0].set_data(pts[:, 0], pts[:, 1])
        elif dr.kind == "nodes":
            art[0].set_data(pts[:, 0], pts[:, 1])
            art[1].set_segments([pts[[i, j]] for i, j in dr.segments])
        else:
            loop = np.vstack([pts, pts[:1]]) if len(pts) > 2 else pts
            art[0].set_data(loop[:, 0], loop[:, 1])
            art[1].set_data(pts[:1, 0], pts[:1, 1])


def _limits(xy: dict) -> tuple:
    allp = np.concatenate([v.reshape(-1, 2) for v in xy.values()]) if xy else np.zeros((1, 2))
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(float((hi - lo).max()), 1e-3)
    pad = 0.08 * span
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


def _fill_box(ax, fig, xl, yl) -> None:
    """Widen the shorter range of the limits so that equal scales fill the axes box."""
    box = ax.get_position()
    w, h = box.width * fig.get_figwidth(), box.height * fig.get_figheight()
    dx, dy = xl[1] - xl[0], yl[1] - yl[0]
    if dx / dy < w / h:
        c, half = 0.5 * (xl[0] + xl[1]), 0.5 * dy * w / h
        ax.set_xlim(c - half, c + half)
    else:
        c, half = 0.5 * (yl[0] + yl[1]), 0.5 * dx * h / w
        ax.set_ylim(c - half, c + half)


def _triad(ax, P) -> None:
    """The inertial axes' directions in the oblique view, in the lower left corner."""
    o = np.array([0.1, 0.12])
    for k, label in enumerate("xyz"):
        d = P[:, k] * 0.07
        ax.annotate("", xy=o + d, xytext=o, xycoords="axes fraction",
                    arrowprops=dict(arrowstyle="->", color="0.3", lw=1))
        ax.text(*(o + 1.25 * d), label, transform=ax.transAxes, fontsize=8, color="0.3", ha="center", va="center")


def _figure(size, dpi, cls=None):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = (cls or Figure)(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _sheet_class():
    from matplotlib.figure import Figure

    class Sheet(Figure):
        """A figure whose drawing is one finished RGBA picture, pixel for pixel (``frame``, rows bottom
        up): what the movie writers save."""

        frame = None

        def draw(self, renderer):
            gc = renderer.new_gc()
            renderer.draw_image(gc, 0, 0, self.frame)
            gc.restore()
    return Sheet


def write_video(kin: Kinematics, t, X, p, U, path: Path, magnify: float, fps: float = 20.0,
                size=(640, 480), fmt: str = "auto", title: str = "") -> str:
    """Render the states ``X`` (rows, at times ``t``) into a video at ``path`` (its suffix is replaced by
    the format's). Returns the format written (``mp4`` or ``gif``); see :func:`video_format`.

    The axes, ticks and labels are drawn once; each frame restores that background and draws the
    bodies and the clock on it (blitting), and the finished picture goes to matplotlib's movie
    writer (``FFMpegWriter`` or ``PillowWriter``) through a second figure that draws only that picture.
    """
    import matplotlib
    from matplotlib import animation
    fmt, exe = video_format(fmt)
    pos = kin.positions(t, X, p, U, magnify)
    P = projection(kin.prep.scene.planar)
    xy = {name: v @ P.T for name, v in pos.items()}
    dpi = 100
    fig = _figure(size, dpi)
    ax = fig.add_subplot()
    arts = _artists(ax, kin)
    xl, yl = _limits(xy)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]" if kin.prep.scene.planar else "oblique view (azimuth -60°, elevation 30°) [m]")
    if kin.prep.scene.planar:
        ax.set_ylabel("y [m]")
    ax.set_title(f"{title}  deformation ×{magnify:g}" if title else f"deformation ×{magnify:g}", fontsize=10)
    if len(kin.names) > 1:
        ax.legend(loc="upper right", fontsize=7)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", family="monospace", fontsize=9)
    if not kin.prep.scene.planar:
        _triad(ax, P)
    fig.tight_layout()
    _fill_box(ax, fig, xl, yl)
    moving = [a for art in arts.values() for a in art] + [clock]
    for a in moving:
        a.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    sheet = _figure(size, dpi, _sheet_class())          # the finished frames, for the writer
    writer = (animation.FFMpegWriter(fps=fps, codec="h264", bitrate=-1) if fmt == "mp4"
              else animation.PillowWriter(fps=fps))
    path = Path(path).with_suffix("." + fmt)
    rc = {"animation.ffmpeg_path": exe} if exe else {}
    with matplotlib.rc_context(rc), atomic_output(path, suffix="." + fmt) as tmp:
        with writer.saving(sheet, tmp, dpi):
            for k in range(len(t)):
                _update(arts, kin, xy, k)
                clock.set_text(f"t = {t[k]:.4g} s")
                fig.canvas.restore_region(background)
                for a in moving:
                    ax.draw_artist(a)
                sheet.frame = np.asarray(fig.canvas.buffer_rgba())[::-1].copy()
                writer.grab_frame()
    log.info("wrote %s: %d frames, %dx%d, magnification %g", path, len(t), size[0], size[1], magnify)
    return fmt


def run_animate(scene, out, magnify: float | None = None, frames: int = 100, fps: float = 20.0,
                size=(640, 480), fmt: str = "auto", cache=None, progress=None) -> dict:
    """Everything ``symflex animate`` does: simulate the scene, write ``out/animation.mp4`` (or ``.gif``).

    Parameters
    ----------
    scene : Scene
    out : path
        Output directory (created if missing).
    magnify : float, optional
        Deformation magnification; default :func:`symflex.shapes.default_magnification` of the
        run's largest deflection (``TARGET`` of the body's size).
    frames, fps, size, fmt
        Frame count (rows of the output grid; at most its length), frames per second, pixel size
        (width, height), ``auto``/``mp4``/``gif``.
    cache : path, optional
        Build cache directory.
    progress : callable, optional
        Receives progress messages.

    Returns
    -------
    dict
        ``file``, ``format``, ``magnify``, ``default_magnify`` (whether chosen here), ``frames``,
        ``size``, ``deflection`` (ratio to the body's size, body, deflection m, size m).
    """
    from .outdir import OutputDirError
    from .pipeline import build, parameter_vector, prepare
    from .run import load_model, simulate_scene
    check_options(magnify, frames, fps, size)
    fmt_used, _ = video_format(fmt)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not os.access(out, os.W_OK):
            raise PermissionError(13, "not writable")
    except OSError as e:
        raise OutputDirError(f"--out {out}: cannot write the video there ({e.strerror or e})") from None
    say = progress or (lambda msg: None)
    prep = prepare(scene)
    b = build(prep, cache, say)
    say(f"integrating {scene.simulation.t_end:g} s with {scene.simulation.integrator}")
    res = simulate_scene(prep, b)
    say("kinematics of the drawn bodies")
    kin = Kinematics(prep)
    kin.check_layout(res.layout.x)
    model = load_model(b)
    pc = parameter_vector(prep, model.layout)
    rows = frame_rows(len(res.t), frames)
    t, X = res.t[rows], res.x[rows]
    U = np.array([model.u_or_default(tk, pc) for tk in t]).reshape(len(t), -1)
    defl = kin.largest_deflection(res.x)
    m = default_magnification(defl[0], TARGET) if magnify is None else float(magnify)
    say(f"rendering {len(t)} frames ({fmt_used}, {size[0]}x{size[1]}), magnification {m:g}")
    fmt_used = write_video(kin, t, X, kin.parameters(), U, out / "animation", m, fps, size, fmt, scene.name)
    return {"file": out / f"animation.{fmt_used}", "format": fmt_used, "magnify": m, "default_magnify": magnify is None,
            "frames": len(t), "size": tuple(size), "deflection": defl}
