"""Natural frequencies of the linearized system about a steady motion, and Campbell sweeps.

The compiled model is linearized at time ``t`` (a steady motion: a constant
hub speed, or a free body at rest) about its equilibrium: modal coordinates
with zero rates where the accelerations vanish (found by Newton's method),
rigid-body coordinates as given. The Jacobian comes from the generated
``jac_<model>_ode`` function. A sweep changes a scene parameter only: the
parameter vector changes, the compiled code is reused.

Each mode's kinetic energy is split among the bodies (modal participation): with the mass matrix
M at the equilibrium and the velocity part v of the mode's state eigenvector (made real at the
phase of maximum norm), body b's share is v_b^T (M v)_b / v^T M v over the speeds that are body
b's own (its joint speeds and modal rates). The shares sum to one.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from .pipeline import Build, Prepared, parameter_vector
from .run import initial_x, load_model

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Modes:
    frequencies_hz: np.ndarray   # undamped-equivalent |lambda| / 2 pi of each oscillatory pair, ascending
    damping_ratios: np.ndarray
    eigenvalues: np.ndarray      # all eigenvalues of the state matrix
    state: np.ndarray            # the equilibrium linearized about
    vectors: np.ndarray | None = None   # state eigenvectors of the oscillatory modes (columns), as frequencies_hz
    bodies: tuple = ()                  # the scene's body names, the columns of ``shares``
    shares: np.ndarray | None = None    # (modes, bodies): each body's share of the mode's kinetic energy

    def dominant(self, k: int) -> tuple:
        """(body, share) of the body with the largest kinetic-energy share in mode ``k`` (0-based)."""
        j = int(np.argmax(self.shares[k]))
        return self.bodies[j], float(self.shares[k, j])


def _modal_slices(layout):
    n = layout.n_modes
    k = layout.n_lambda
    q_eta = slice(layout.n_q - n, layout.n_q - k)              # elastic modal coordinates
    w_eta = slice(layout.n_q + layout.n_w - n, layout.n_q + layout.n_w)
    return q_eta, w_eta


def equilibrium(model, t: float, x0: np.ndarray, p: np.ndarray, iters: int = 30) -> np.ndarray:
    """Modal coordinates where the modal accelerations vanish (rates zero), by Newton's method."""
    lay = model.layout
    q_eta, w_eta = _modal_slices(lay)
    x = x0.copy()
    x[w_eta] = 0.0
    ode = model.function("ode")
    jac = ode.jacobian()
    u = model.u_or_default(t, p)
    idx_q = np.arange(x.size)[q_eta]
    idx_a = np.arange(x.size)[w_eta][: idx_q.size]
    for _ in range(iters):
        xdot = np.array(ode(t, x, np.zeros(0), p, u)[0]).ravel()
        r = xdot[idx_a]
        if np.abs(r).max(initial=0.0) < 1e-12 * max(1.0, np.abs(xdot).max()):
            break
        J = np.array(jac(t, x, np.zeros(0), p, u, 0, 0, 0, 0)[1])
        x[idx_q] -= np.linalg.solve(J[np.ix_(idx_a, idx_q)], r)
    return x


def linear_modes(prep: Prepared, b: Build, t: float | None = None, parameters: dict | None = None) -> Modes:
    """Frequencies and damping ratios of the model linearized at time ``t``."""
    scene = prep.scene if not parameters else replace(prep.scene, parameters={**prep.scene.parameters, **parameters})
    prep = replace(prep, scene=scene)
    model = load_model(b)
    lay = model.layout
    p = parameter_vector(prep, lay)
    t = scene.simulation.t_end if t is None else float(t)
    x = equilibrium(model, t, initial_x(scene, lay), p)
    jac = model.function("ode").jacobian()
    u = model.u_or_default(t, p)
    A = np.array(jac(t, x, np.zeros(0), p, u, 0, 0, 0, 0)[1])
    ev, V = np.linalg.eig(A)
    osc = np.flatnonzero(ev.imag > 1e-9 * max(1.0, np.abs(ev).max()))
    osc = osc[np.argsort(np.abs(ev[osc]), kind="stable")]
    mag = np.abs(ev[osc])
    freqs = mag / (2 * np.pi)
    zeta = -ev[osc].real / mag
    M = np.array(model.function("mass")(t, x, p, u))
    bodies = tuple(bd.name for bd in scene.bodies)
    shares = energy_shares(M, V[lay.n_q:, osc], body_speeds(scene, lay))
    return Modes(freqs, zeta, ev, x, V[:, osc], bodies, shares)


def body_speeds(scene, layout) -> dict:
    """{body: indices into the speeds w (the last ``n_w`` entries of x) that are its own}: its joint
    speeds and modal rates, found by the body's name prefix (:func:`symflex.system.name_prefix`); in a
    one-body scene every speed is the body's. A body with no speeds of its own (rigid on a fixed
    joint) has none: its motion is carried by, and its energy counted with, the speeds of others."""
    from .system import name_prefix
    names = layout.x[layout.n_q:layout.n_q + layout.n_w]
    out = {bd.name: [] for bd in scene.bodies}
    if not scene.jointed:
        out[scene.bodies[0].name] = list(range(len(names)))
        return out
    prefixes = sorted(((name_prefix(scene, b), b) for b in out), key=lambda e: -len(e[0]))
    for i, nm in enumerate(names):
        owner = next((b for pre, b in prefixes if nm.startswith(pre)), None)
        if owner is None:
            raise ValueError(f"state {nm!r} belongs to no body (bodies: {', '.join(out)})")
        out[owner].append(i)
    return out


def energy_shares(M: np.ndarray, V: np.ndarray, speeds: dict) -> np.ndarray:
    """Each body's share of each mode's kinetic energy: (modes, bodies), rows summing to one.

    ``V``: the speed parts of the modes' eigenvectors (columns), complex; each is made real at the
    phase of maximum norm, v = Re(exp(i phi) z), and body b's share is v_b^T (M v)_b / v^T M v.
    """
    out = np.zeros((V.shape[1], len(speeds)))
    for k in range(V.shape[1]):
        z = V[:, k]
        v = np.real(np.exp(-0.5j * np.angle(np.sum(z * z))) * z)
        Mv = M @ v
        total = v @ Mv
        for j, idx in enumerate(speeds.values()):
            out[k, j] = v[idx] @ Mv[idx] / total
    return out


def campbell(prep: Prepared, b: Build, parameter: str, values, t: float | None = None, progress=None) -> list[Modes]:
    """Linear modes for each value of a scene parameter (the same compiled code throughout)."""
    if parameter not in prep.scene.parameters:
        raise ValueError(f"analysis.sweep.parameter: unknown parameter {parameter!r}; the scene has "
                         f"{', '.join(prep.scene.parameters) or 'no parameters'}")
    out = []
    for i, v in enumerate(values):
        if progress:
            progress(f"sweep {parameter} = {v:g} ({i + 1}/{len(values)})")
        out.append(linear_modes(prep, b, t, {parameter: float(v)}))
    return out


def mode_rows(m, an) -> list:
    """The rows ``symflex modes`` prints and writes to modes.csv: (mode, frequency in Hz, damping
    ratio, omega_bar = 2 pi f x ``frequency_scale`` or None, dominant body, its share, every body's
    share in the order of ``m.bodies``), for the first ``an.n_frequencies``. Without shares
    (``m.shares`` None) the last three are None."""
    sc = an.frequency_scale
    shares = getattr(m, "shares", None)
    rows = []
    for k, (f, z) in enumerate(zip(m.frequencies_hz[:an.n_frequencies], m.damping_ratios), start=1):
        part = (*m.dominant(k - 1), tuple(float(v) for v in shares[k - 1])) if shares is not None else (None,) * 3
        rows.append((k, float(f), float(z), 2 * np.pi * float(f) * sc if sc else None, *part))
    return rows


def run_modes(scene, out, cache=None, progress=None) -> dict:
    """Everything ``symflex modes`` does: modes.csv, and with a sweep campbell.csv and campbell.png."""
    import csv
    import io
    from pathlib import Path

    from .codegen import write_atomic
    from .pipeline import build, prepare
    say = progress or (lambda msg: None)
    prep = prepare(scene)
    b = build(prep, cache, say)
    an = scene.analysis
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    say("linearizing")
    m = linear_modes(prep, b, an.time)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    rows = mode_rows(m, an)
    w.writerow(["mode", "frequency_hz", "damping_ratio"] + (["omega_bar"] if an.frequency_scale else [])
               + ["dominant_body", "share"] + [f"share_{nm}" for nm in m.bodies])
    for k, f, z, wb, dom, sh, shs in rows:
        w.writerow([k, repr(f), repr(z)] + ([repr(wb)] if wb is not None else []) + [dom, repr(sh)]
                   + [repr(v) for v in shs])
    files["modes"] = out / "modes.csv"
    write_atomic(files["modes"], buf.getvalue())
    from . import plots
    t_lin = scene.simulation.t_end if an.time is None else float(an.time)
    files["modes_png"] = out / "modes.png"
    say("plotting the mode shapes")
    shown = plots.plot_mode_shapes(prep, b, m, t_lin, files["modes_png"], scene.name,
                                   min(an.n_frequencies, plots.SHOW))
    result = {"modes": m, "files": files, "mode_shapes": shown, "rows": rows}
    if an.sweep_parameter:
        sweep = campbell(prep, b, an.sweep_parameter, an.sweep_values, an.time, say)
        nf = an.n_frequencies
        if an.frequency_scale:
            cols = [f"omega{k}_bar" for k in range(1, nf + 1)]
            conv = 2 * np.pi * an.frequency_scale
        else:
            cols = [f"f{k}_hz" for k in range(1, nf + 1)]
            conv = 1.0
        table = np.full((len(sweep), nf), np.nan)
        for i, s in enumerate(sweep):
            k = min(nf, s.frequencies_hz.size)
            table[i, :k] = s.frequencies_hz[:k] * conv
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([an.sweep_parameter, *cols])
        for v, row in zip(an.sweep_values, table):
            w.writerow([repr(float(v)), *(repr(float(x)) for x in row)])
        files["campbell"] = out / "campbell.csv"
        write_atomic(files["campbell"], buf.getvalue())
        files["campbell_png"] = out / "campbell.png"
        rates = plots.rotation_rates(prep, sweep, an.sweep_parameter, an.sweep_values, t_lin, b)
        lines = plots.engine_orders(rates, conv)
        plots.plot_campbell(an.sweep_parameter, np.array(an.sweep_values), table, cols, files["campbell_png"],
                            scene.name, lines)
        result["campbell"] = (np.array(an.sweep_values), table, cols)
        result["rotation_rates"], result["engine_orders"] = rates, lines
    return result

