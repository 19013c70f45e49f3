"""Linear state-space models ``dx = A dx + B du``, ``dy = C dx + D du`` of a built scene (``symflex linearize``).

The operating point is the steady motion of ``analysis`` (:func:`symflex.linearize.equilibrium`:
modal coordinates where the accelerations vanish, rates zero, at ``analysis.time``; the inputs at
their defaults then), or the state of the run at a time ``T`` (``from_run``: simulated from the
scene's initial state, the inputs at their defaults at ``T``). The model is frozen at that time:
a time-varying scene (a prescribed motion, an input's default) is linearized at ``t_op``.

Where each matrix comes from is recorded in :attr:`LinearModel.methods`:

* ``A``, ``B``: ``jac_ode`` (the generated Jacobian of the explicit form, blocks ode/x and ode/u);
  else ``jac_dae`` (the generated DAE Jacobian, through the implicit function theorem: with
  alg(x, z, u) = 0, dz/dx = -alg_z^-1 alg_x, exact); else ``finite_difference`` (central
  differences of the compiled ``ode``);
* ``C``, ``D``: ``jac_outputs`` (generated for SX output functions, :func:`symflex.functions.output_jacobian`);
  else ``finite_difference`` (central differences of the compiled ``outputs``: composed models, and
  outputs that need the accelerations).

The state contains every coordinate of the model, dependent ones of closed loops included, and A
includes the constraint stabilisation of the index-1 form: it is not a minimal realisation there.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

FD_STEP = 6e-6     # central differences: relative step (about eps^(1/3)); truncation and round-off ~1e-10


@dataclass(frozen=True)
class LinearModel:
    """A, B, C, D about an operating point, with the names and units of x, u and y."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    t_op: float
    x_op: np.ndarray
    u_op: np.ndarray
    y_op: np.ndarray
    xdot_op: np.ndarray            # the ODE at the point (zero at an equilibrium; else the affine term)
    state_names: tuple
    input_names: tuple
    output_names: tuple
    state_units: tuple
    input_units: tuple
    output_units: tuple
    operating_point: str           # "equilibrium" or "run"
    methods: dict = field(default_factory=dict)   # {"A": ..., "B": ..., "C": ..., "D": ...}
    scene: str = ""

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)

    def oscillatory(self) -> tuple[np.ndarray, np.ndarray]:
        """(frequencies in Hz, damping ratios) of the eigenvalue pairs with a positive imaginary part,
        ascending: |lambda| / 2 pi and -Re(lambda) / |lambda| (as ``symflex modes``)."""
        ev = self.eigenvalues
        osc = ev[ev.imag > 1e-9 * max(1.0, np.abs(ev).max(initial=0.0))]
        mag = np.abs(osc)
        k = np.argsort(mag)
        return mag[k] / (2 * np.pi), -osc.real[k] / mag[k]


# -- derivatives ---------------------------------------------------------------------------------

def central_difference(fun, v: np.ndarray, step: float = FD_STEP) -> np.ndarray:
    """d fun / dv by central differences, column by column (step ``step * max(1, |v_j|)``)."""
    v = np.asarray(v, dtype=float)
    cols = []
    for j in range(v.size):
        h = step * max(1.0, abs(v[j]))
        vp, vm = v.copy(), v.copy()
        vp[j] += h
        vm[j] -= h
        cols.append((np.asarray(fun(vp)) - np.asarray(fun(vm))) / (2 * h))
    n = np.asarray(fun(v)).size
    return np.column_stack(cols) if cols else np.zeros((n, 0))


def _vec(r) -> np.ndarray:
    return np.array(r).ravel()


def have(manifest, key: str) -> bool:
    """Whether the library of ``manifest`` holds the function ``key``."""
    return any(row.key == key for row in manifest.functions)


def state_matrices(model, manifest, t, x, p, u, method: str = "auto") -> tuple:
    """The Jacobians of the ODE form in x and u at (t, x, u).

    Parameters
    ----------
    model : LoadedModel
        The compiled model.
    manifest : Manifest
        Its build's manifest (which ``jac_*`` functions the library holds).
    t, x, p, u
        Time, state, parameter vector and inputs.
    method : str
        ``auto`` (``jac_ode``, else ``jac_dae``, else ``finite_difference``) or one of those names; a
        generated Jacobian asked for but absent is an error.

    Returns
    -------
    tuple
        (A, B, the method used).
    """
    e = np.zeros(0)              # the ODE form's empty z
    if method == "auto":
        method = "jac_ode" if have(manifest, "jac_ode") else "jac_dae" if have(manifest, "jac_dae") \
            else "finite_difference"
    if method in ("jac_ode", "jac_dae") and not have(manifest, method):
        raise ValueError(f"linearize: the library has no {method} (build.jacobian: symbolic, or a smaller model)")
    if method == "jac_ode":
        J = model.function("ode").jacobian()(t, x, e, p, u, 0, 0, 0, 0)
        return np.array(J[1]), np.array(J[4]).reshape(x.size, u.size), method
    if method == "jac_dae":
        z = model.consistent_z(t, x, p, u)
        J = model.function("dae").jacobian()(t, x, z, p, u, 0, 0, 0, 0)
        nx, nz, nu = x.size, z.size, u.size
        ode_x, ode_z, ode_u = (np.array(J[i]).reshape(nx, n) for i, n in ((1, nx), (2, nz), (4, nu)))
        alg_x, alg_z, alg_u = (np.array(J[i]).reshape(nz, n) for i, n in ((6, nx), (7, nz), (9, nu)))
        dz = -np.linalg.solve(alg_z, np.hstack([alg_x, alg_u]))
        return ode_x + ode_z @ dz[:, :x.size], ode_u + ode_z @ dz[:, x.size:], method
    if method != "finite_difference":
        raise ValueError(f"linearize: method must be auto, jac_ode, jac_dae or finite_difference, got {method!r}")
    ode = model.function("ode")
    log.info("linearize: no generated Jacobian of the ODE form; A and B by central differences")
    A = central_difference(lambda v: _vec(ode(t, v, e, p, u)[0]), x)
    B = central_difference(lambda v: _vec(ode(t, x, e, p, v)[0]), u) if u.size else np.zeros((x.size, 0))
    return A, B, method


def output_matrices(model, manifest, t, x, p, u) -> tuple:
    """(C, D, method): the Jacobians of the outputs in x and u (``jac_outputs`` or ``finite_difference``)."""
    ny = len(model.layout.y)
    if not ny:
        return np.zeros((0, x.size)), np.zeros((0, u.size)), "none"
    fo = model.function("outputs")
    if have(manifest, "jac_outputs"):
        J = fo.jacobian()(t, x, p, u, 0)
        return np.array(J[1]).reshape(ny, x.size), np.array(J[3]).reshape(ny, u.size), "jac_outputs"
    log.info("linearize: the outputs have no generated Jacobian (an MX output function: a composed model, "
             "or outputs through the accelerations); C and D by central differences")
    C = central_difference(lambda v: _vec(fo(t, v, p, u)), x)
    D = central_difference(lambda v: _vec(fo(t, x, p, v)), u) if u.size else np.zeros((ny, 0))
    return C, D, "finite_difference"


# -- units ---------------------------------------------------------------------------------------

def units(scene, layout) -> tuple:
    """(state, input, output) units (:mod:`symflex.units`); ``""`` where none is fixed (quaternions,
    modal amplitudes of some frames, outputs of no single unit)."""
    from .units import output_units, state_units
    outs = dict(zip((o.name for o in scene.outputs), output_units(scene)))
    u_units = tuple(str(e.get("unit") or "") for e in layout.u_entries)
    return (tuple(u or "" for u in state_units(scene, layout)), u_units,
            tuple(outs.get(nm) or "" for nm in layout.y))


# -- the operating point and the model -----------------------------------------------------------

def operating_time(scene, time: float | None) -> float:
    """The linearization time: ``time``, else ``analysis.time``, else ``simulation.t_end``."""
    t = time if time is not None else scene.analysis.time if scene.analysis.time is not None \
        else scene.simulation.t_end
    if not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
        raise ValueError(f"linearize: --time must be a finite time >= 0 s, got {t!r}")
    return float(t)


def run_state(prep, model, p, t: float) -> np.ndarray:
    """x(t) of the scene's run from its initial state (the inputs at their defaults), on the scene's
    output spacing and integrator."""
    from .run import consistent_x0
    from .simulate import Options, integrate
    sim = prep.scene.simulation
    x0 = consistent_x0(prep, model, p)
    if t == 0.0:
        return x0
    n = max(1, round(t / (sim.t_end / max(sim.n_output - 1, 1))))
    grid = np.linspace(0.0, t, n + 1)
    res = integrate(model, x0, p, grid, Options(sim.integrator, sim.rtol, sim.atol, sim.rk_steps, sim.max_num_steps))
    return res.x[-1].copy()


def linearize_built(prep, b, time: float | None = None, from_run: bool = False, method: str = "auto") -> LinearModel:
    """The linear model of a prepared and built scene (see the module docstring).

    Parameters
    ----------
    prep : Prepared
        The prepared scene.
    b : Build
        Its build.
    time : float, optional
        The linearization time (default ``analysis.time``, else ``simulation.t_end``).
    from_run : bool
        Linearize about the run's state at ``time`` instead of the steady motion.
    method : str
        How to get A and B (:func:`state_matrices`).

    Returns
    -------
    LinearModel

    Raises
    ------
    ValueError
        A bad time, or a matrix with non-finite entries.
    """
    from .linearize import equilibrium
    from .pipeline import parameter_vector
    from .run import initial_x, load_model
    scene = prep.scene
    model = load_model(b)
    lay = model.layout
    p = parameter_vector(prep, lay)
    t = operating_time(scene, time)
    if from_run:
        x = run_state(prep, model, p, t)
    else:
        x = equilibrium(model, t, initial_x(scene, lay), p)
    u = model.u_or_default(t, p)
    A, B, m_ab = state_matrices(model, b.manifest, t, x, p, u, method)
    C, D, m_cd = output_matrices(model, b.manifest, t, x, p, u)
    xdot = _vec(model.function("ode")(t, x, np.zeros(0), p, u)[0])
    y = _vec(model.function("outputs")(t, x, p, u)) if lay.y else np.zeros(0)
    su, uu, yu = units(scene, lay)
    for nm, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise ValueError(f"linearize: {nm} has non-finite entries at t = {t:g} s (the operating point is "
                             "singular: a locked or degenerate configuration?)")
    return LinearModel(A, B, C, D, t, x, u, y, xdot, tuple(lay.x), tuple(lay.u), tuple(lay.y), su, uu, yu,
                       "run" if from_run else "equilibrium", {"A": m_ab, "B": m_ab, "C": m_cd, "D": m_cd},
                       scene.name)


# -- files and python-control --------------------------------------------------------------------

def _arrays(lin: LinearModel) -> dict:
    s = lambda v: np.array(list(v), dtype=str) if len(v) else np.zeros(0, dtype="<U1")   # noqa: E731
    return {"A": lin.A, "B": lin.B, "C": lin.C, "D": lin.D, "t_op": np.float64(lin.t_op), "x_op": lin.x_op,
            "u_op": lin.u_op, "y_op": lin.y_op, "xdot_op": lin.xdot_op,
            "state_names": s(lin.state_names), "input_names": s(lin.input_names), "output_names": s(lin.output_names),
            "state_units": s(lin.state_units), "input_units": s(lin.input_units), "output_units": s(lin.output_units),
            "operating_point": np.array(lin.operating_point), "scene": np.array(lin.scene),
            "method_A": np.array(lin.methods["A"]), "method_B": np.array(lin.methods["B"]),
            "method_C": np.array(lin.methods["C"]), "method_D": np.array(lin.methods["D"])}


def write_linear(lin: LinearModel, out) -> dict:
    """``linear.npz`` (numpy) and ``linear.mat`` (MATLAB, scipy.io.savemat) in ``out``, each written to a
    temporary name and renamed; returns {"npz": path, "mat": path}."""
    import scipy.io

    from .codegen import atomic_output
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    arr = _arrays(lin)
    files = {"npz": out / "linear.npz", "mat": out / "linear.mat"}
    with atomic_output(files["npz"], suffix=".npz") as tmp:
        np.savez(tmp, **arr)
    # name lists as cell arrays of char (MATLAB's cellstr), vectors as columns
    mat = {k: (np.array(list(v), dtype=object) if v.dtype.kind == "U" and v.ndim == 1 else v) for k, v in arr.items()}
    with atomic_output(files["mat"], suffix=".mat") as tmp:
        scipy.io.savemat(tmp, mat, appendmat=False, oned_as="column")
    return files


def read_linear(path) -> LinearModel:
    """A :class:`LinearModel` from ``linear.npz`` (as :func:`write_linear` writes it)."""
    with np.load(Path(path), allow_pickle=False) as d:
        g = lambda k: tuple(str(v) for v in d[k])   # noqa: E731
        return LinearModel(d["A"], d["B"], d["C"], d["D"], float(d["t_op"]), d["x_op"], d["u_op"], d["y_op"],
                           d["xdot_op"], g("state_names"), g("input_names"), g("output_names"), g("state_units"),
                           g("input_units"), g("output_units"), str(d["operating_point"]),
                           {k: str(d[f"method_{k}"]) for k in "ABCD"}, str(d["scene"]))


def signal_names(names) -> list:
    """Names python-control accepts (no '.'): '.' becomes '_', a clash gets a suffix ``_2``, ``_3``, ..."""
    out, seen = [], set()
    for nm in names:
        base = nm.replace(".", "_")
        cand, k = base, 2
        while cand in seen:
            cand, k = f"{base}_{k}", k + 1
        seen.add(cand)
        out.append(cand)
    return out


def to_control(lin: LinearModel):
    """The linear model as a ``control.StateSpace`` (python-control >= 0.10, the ``control`` extra), its
    signals named after the state, input and output names (``.`` replaced by ``_``, see :func:`signal_names`)."""
    try:
        import control
    except ImportError:
        raise ImportError("to_control needs python-control: pip install 'symflex[control]' "
                          "(or pip install 'control>=0.10')") from None
    return control.ss(lin.A, lin.B, lin.C, lin.D, states=signal_names(lin.state_names),
                      inputs=signal_names(lin.input_names), outputs=signal_names(lin.output_names),
                      name=lin.scene or None)


def summary_lines(lin: LinearModel, n_frequencies: int = 6) -> list[str]:
    """A short table: sizes, the operating point, the methods and the eigenvalues' frequencies."""
    f, z = lin.oscillatory()
    ev = lin.eigenvalues
    n_real = int(np.sum(np.abs(ev.imag) <= 1e-9 * max(1.0, np.abs(ev).max(initial=0.0))))
    lines = [f"linear model of {lin.scene}: {len(lin.state_names)} states, {len(lin.input_names)} inputs, "
             f"{len(lin.output_names)} outputs",
             f"operating point: {lin.operating_point} at t = {lin.t_op:g} s (|xdot| = "
             f"{np.abs(lin.xdot_op).max(initial=0.0):.3g})",
             f"A, B from {lin.methods['A']}; C, D from {lin.methods['C']}",
             f"eigenvalues: {len(ev)} ({f.size} oscillatory pairs, {n_real} real)"]
    for k, (fk, zk) in enumerate(zip(f[:n_frequencies], z), start=1):
        lines.append(f"  mode {k:3d}  {fk: .9g} Hz  damping ratio {zk + 0.0: .3g}")   # (+ 0.0: no -0)
    return lines


def run_linearize(scene, out, time: float | None = None, from_run: bool = False, cache=None,
                  progress=None) -> dict:
    """Everything ``symflex linearize`` does: prepare, build (or reuse), linearize, write the files.

    Parameters
    ----------
    scene : Scene
        The scene.
    out : path
        Output directory (created if needed).
    time, from_run
        As :func:`linearize_built`; a bad time is refused before the build.
    cache : path, optional
        Build cache directory.
    progress : callable, optional
        ``progress(message)``.

    Returns
    -------
    dict
        ``{"linear": LinearModel, "files": {"npz": path, "mat": path}}``.
    """
    from .pipeline import build, prepare
    say = progress or (lambda msg: None)
    t = operating_time(scene, time)      # a bad time fails before the build
    prep = prepare(scene)
    b = build(prep, cache, say)
    say(f"linearizing at t = {t:g} s ({'the run' if from_run else 'the steady motion'})")
    lin = linearize_built(prep, b, t, from_run)
    if "finite_difference" in lin.methods.values():
        say(f"note: A, B from {lin.methods['A']}, C, D from {lin.methods['C']}")
    return {"linear": lin, "files": write_linear(lin, out)}
