"""Pictures of ``symflex modes``: the mode shapes of the linearized system, and the Campbell diagram
with its engine-order lines.

``modes.png`` shows, for each of the lowest oscillatory modes of the linearized system (the modes
of ``modes.csv``, in its order), the whole scene displaced along the mode's eigenvector: the
eigenvector's position part (joint and modal coordinates) is added to the equilibrium state
with its phase chosen to make it real (the largest real part), scaled so that the largest
displacement of a drawn point is 10 % of the scene's size or the largest elastic
deflection 10 % of its body's size, whichever is smaller, and drawn with the kinematics of
:mod:`symflex.shapes` over the equilibrium in grey. These are the system's modes (coupled through
the joints and the motion), not each body's own modes.

``campbell.png`` gains the engine-order lines n Omega / 2 pi (n = 1 ... 4) when the sweep parameter
sets the rotation rate: Omega is the angular speed of the scene's first body's frame at the
linearization point, evaluated for every swept value; if it changes along the sweep, the lines
are drawn (in the diagram's units: Hz, or omega x ``frequency_scale``).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from .codegen import atomic_output
from .shapes import Kinematics, projection

log = logging.getLogger(__name__)

SHOW = 6            # at most this many modes in modes.png
ENGINE_ORDERS = (1, 2, 3, 4)
SHAPE_FRACTION = 0.1


def _figure(w, h):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    with atomic_output(Path(path), suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)


def state_matrix(prep, b, t: float, x: np.ndarray, scene=None) -> np.ndarray:
    """A = d(xdot)/dx of the compiled ODE at (t, x), the scene's parameters and default inputs."""
    from .pipeline import parameter_vector
    from .run import load_model
    model = load_model(b)
    p = parameter_vector(prep if scene is None else replace(prep, scene=scene), model.layout)
    jac = model.function("ode").jacobian()
    return np.array(jac(t, x, np.zeros(0), p, model.u_or_default(t, p), 0, 0, 0, 0)[1])


def real_shape(z: np.ndarray) -> np.ndarray:
    """The real vector Re(exp(i phi) z) with the phase phi that maximizes its norm."""
    phi = -0.5 * np.angle(np.sum(z * z))
    return np.real(np.exp(1j * phi) * z)


def system_modes(prep, b, modes, t: float, n_show: int = SHOW) -> list:
    """The lowest oscillatory modes of the linearized system: [(frequency Hz, damping ratio, position
    shape (n_q,))], ordered as :func:`symflex.linearize.linear_modes` orders its frequencies."""
    from .run import load_model
    nq = load_model(b).layout.n_q
    A = state_matrix(prep, b, t, modes.state)
    ev, V = np.linalg.eig(A)
    osc = np.flatnonzero(ev.imag > 1e-9 * max(1.0, np.abs(ev).max()))
    osc = osc[np.argsort(np.abs(ev[osc]), kind="stable")][:n_show]
    out = []
    for k, i in enumerate(osc):
        f, zeta = abs(ev[i]) / (2 * np.pi), -ev[i].real / abs(ev[i])
        if k < modes.frequencies_hz.size and not np.isclose(f, modes.frequencies_hz[k], rtol=1e-6):
            log.warning("mode %d: %.9g Hz here against %.9g Hz in modes.csv", k + 1, f, modes.frequencies_hz[k])
        out.append((f, zeta, real_shape(V[:nq, i])))
    return out


def mode_configurations(kin: Kinematics, t: float, x_eq: np.ndarray, shape: np.ndarray, U=None,
                        fraction: float = SHAPE_FRACTION) -> tuple:
    """(equilibrium points, displaced points, scale): the drawn points at ``x_eq`` and at ``x_eq`` plus the
    position ``shape`` times a scale that moves no point by more than ``fraction`` of the scene's size and
    deflects no body by more than ``fraction`` of its own size (to first order)."""
    p = kin.parameters()
    base = kin.positions([t], x_eq[None, :], p, U)
    allp = np.concatenate([v[0] for v in base.values()])
    size = float(np.linalg.norm(allp.max(axis=0) - allp.min(axis=0))) or 1.0
    dx = np.zeros_like(x_eq)
    dx[:shape.size] = shape / max(np.abs(shape).max(), 1e-300)
    eps = 1e-6
    probe = kin.positions([t], (x_eq + eps * dx)[None, :], p, U)
    lin = max(float(np.linalg.norm(probe[n][0] - base[n][0], axis=1).max()) for n in base) / eps
    ratio, *_ = kin.largest_deflection(dx[None, :])       # the elastic part, relative to each body's size
    scale = min(fraction * size / lin if lin > 0 else np.inf, fraction / ratio if ratio > 0 else np.inf)
    scale = 0.0 if not np.isfinite(scale) else scale
    moved = kin.positions([t], (x_eq + scale * dx)[None, :], p, U)
    return {n: v[0] for n, v in base.items()}, {n: v[0] for n, v in moved.items()}, scale


def plot_mode_shapes(prep, b, modes, t: float, path: Path, title: str = "", n_show: int = SHOW) -> list:
    """Write ``modes.png`` (see the module doc) with the lowest ``n_show`` modes; returns them
    (:func:`system_modes`)."""
    from .pipeline import parameter_vector
    from .run import load_model
    kin = Kinematics(prep)
    model = load_model(b)
    kin.check_layout(model.layout.x)
    U = model.u_or_default(t, parameter_vector(prep, model.layout))[None, :]
    shown = system_modes(prep, b, modes, t, n_show)
    P = projection(prep.scene.planar)
    n = max(len(shown), 1)
    cols = min(3, n)
    rows = -(-n // cols)
    fig = _figure(3.2 * cols, 2.9 * rows)
    axes = fig.subplots(rows, cols, squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= len(shown):
            ax.set_axis_off()
            continue
        f, zeta, shape = shown[k]
        base, moved, _ = mode_configurations(kin, t, modes.state, shape, U)
        for c, name in enumerate(kin.names):
            kind = kin.drawings[name].kind
            style = "-" if kind == "line" else "o-" if kind == "rigid" else "o"
            b0, b1 = base[name] @ P.T, moved[name] @ P.T
            ax.plot(b0[:, 0], b0[:, 1], style, color="0.75", lw=1.5, ms=3)
            ax.plot(b1[:, 0], b1[:, 1], style, color=f"C{c % 10}", lw=2, ms=4, label=name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"mode {k + 1}: {f:.4g} Hz" + (f", ζ {zeta:.2g}" if abs(zeta) > 1e-9 else ""), fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    if not shown:
        axes[0, 0].text(0.5, 0.5, "no oscillatory modes", ha="center", transform=axes[0, 0].transAxes)
    if len(kin.names) > 1 and shown:
        axes[0, 0].legend(fontsize=6)
    fig.suptitle(f"{title}: modes of the linearized system\n(grey: equilibrium"
                 + (")" if prep.scene.planar else "; oblique view)"), fontsize=9)
    _save(fig, path)
    return shown


def rotation_rates(prep, sweep, parameter: str, values, t: float, b) -> np.ndarray:
    """The angular speed (rad/s) of the scene's first body's frame at each swept value's linearization
    point (``sweep``: the list of :class:`symflex.linearize.Modes`)."""
    from .pipeline import parameter_vector
    from .run import load_model
    kin = Kinematics(prep)
    model = load_model(b)
    out = []
    for v, m in zip(values, sweep):
        scene = replace(prep.scene, parameters={**prep.scene.parameters, parameter: float(v)})
        u = model.u_or_default(t, parameter_vector(replace(prep, scene=scene), model.layout))
        _, _, om = kin.poses([t], m.state[None, :], kin.parameters(scene), u[None, :])
        out.append(float(np.linalg.norm(om[0, 0])))
    return np.array(out)


def engine_orders(rates, conv: float) -> dict | None:
    """{n: n Omega / 2 pi x conv} for n in ENGINE_ORDERS if the rates change along the sweep, else None
    (``conv``: 1 for Hz, 2 pi x frequency_scale for the dimensionless omega_bar)."""
    rates = np.asarray(rates, dtype=float)
    if rates.size < 2 or not np.all(np.isfinite(rates)) or np.ptp(rates) <= 1e-9 * max(np.abs(rates).max(), 1e-300):
        return None
    return {n: n * rates / (2 * np.pi) * conv for n in ENGINE_ORDERS}


def plot_campbell(par, vals, table, cols, path, title, lines: dict | None = None) -> None:
    """Write the Campbell diagram: the swept frequencies, and the engine-order ``lines`` if given."""
    fig = _figure(6, 4.5)
    ax = fig.add_subplot()
    for k, c in enumerate(cols):
        ax.plot(vals, table[:, k], "o-", ms=3, label=c)
    if lines:
        top = np.nanmax(table) if np.isfinite(table).any() else 1.0
        for n, y in lines.items():
            ax.plot(vals, y, "--", color="0.45", lw=0.9, label="engine orders nΩ" if n == ENGINE_ORDERS[0] else None)
            inside = np.flatnonzero(y <= 1.02 * top)
            if inside.size:
                i = inside[-1]
                ax.annotate(f"{n}Ω", (vals[i], y[i]), fontsize=7, color="0.35", xytext=(2, 2),
                            textcoords="offset points")
        ax.set_ylim(0, 1.05 * top)
    ax.set_xlabel(par)
    ax.set_ylabel("frequency" + (" (dimensionless)" if cols[0].startswith("omega") else " [Hz]"))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{title}: Campbell diagram", fontsize=10)
    _save(fig, Path(path))
