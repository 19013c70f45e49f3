"""Natural frequencies of the linearized system about a steady motion, and Campbell sweeps.

The compiled model is linearized at time ``t`` (a steady motion: a constant
hub speed, or a free body at rest) about its equilibrium: modal coordinates
with zero rates where the accelerations vanish (found by Newton's method),
rigid-body coordinates as given. The Jacobian comes from the generated
``jac_<model>_ode`` function. A sweep changes a scene parameter only: the
parameter vector changes, the compiled code is reused.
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
    A = np.array(jac(t, x, np.zeros(0), p, model.u_or_default(t, p), 0, 0, 0, 0)[1])
    ev = np.linalg.eigvals(A)
    osc = ev[ev.imag > 1e-9 * max(1.0, np.abs(ev).max())]
    mag = np.abs(osc)
    order = np.argsort(mag)
    freqs = mag[order] / (2 * np.pi)
    zeta = -osc.real[order] / mag[order]
    return Modes(freqs, zeta, ev, x)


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
    ratio, omega_bar = 2 pi f x ``frequency_scale`` or None), for the first ``an.n_frequencies``."""
    sc = an.frequency_scale
    return [(k, float(f), float(z), 2 * np.pi * float(f) * sc if sc else None)
            for k, (f, z) in enumerate(zip(m.frequencies_hz[:an.n_frequencies], m.damping_ratios), start=1)]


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
    w.writerow(["mode", "frequency_hz", "damping_ratio"] + (["omega_bar"] if an.frequency_scale else []))
    for k, f, z, wb in rows:
        w.writerow([k, repr(f), repr(z)] + ([repr(wb)] if wb is not None else []))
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

