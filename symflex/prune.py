"""``symflex prune``: drop the terms of the equations that stay small along a scene's motion.

The source paper's closing future work: simplify using the relative size of each term. Here:

1. simulate the full model (the scene's effect set);
2. evaluate every additive term of the equations ``M(eta) wdot = f`` along that motion: a term ``t`` of
   ``f_i`` contributes ``t``, a term ``m`` of ``M_ij`` contributes ``m wdot_j`` to row i (and ``m wdot_i``
   to row j; M stays symmetric, so a mass-matrix term goes only if it is small in both rows);
3. drop each term whose largest contribution is below ``tol`` times the largest contribution of any term
   in its row (applied loads and the diagonal of M, which keeps M regular, are never dropped);
4. derive, generate and build the pruned equations (the pruned terms enter the structure hash), re-run,
   and report what was dropped, the operations and the time per evaluation before and after, and the
   error against the full model, on the scene and on a perturbed scene (other initial conditions).
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from .codegen import write_atomic
from .pipeline import Prepared, build, content_digest, derive, prepare
from .run import load_model, simulate_scene
from .simulate import input_values
from .scene import Scene

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Term:
    key: str          # report_key: the entry as symflex.latex.entry_name numbers it (1-based), then the term
    row: int          # row of the equations (index into the generalized velocities)
    col: int | None   # mass-matrix column (None: a forcing term)
    expr: object      # the sympy term
    load: bool        # contains an applied load symbol, or a diagonal mass-matrix term: never dropped


def report_key(i: int, j: int | None, term) -> str:
    """The name of one additive term in the report: its entry numbered as the LaTeX of ``symflex equations``
    numbers it (``M_{i,j}``, ``f_{i}``, 1-based; :func:`symflex.latex.entry_name`), then the term."""
    import sympy as sp

    from .latex import entry_name
    return f"{entry_name(i + 1, None if j is None else j + 1)}:{sp.sstr(term)}"


_REPORT_KEY = re.compile(r"^(?:M_\{(\d+),(\d+)\}|f_\{(\d+)\}):(.*)$", re.S)


def structure_key(key: str) -> str:
    """The key :func:`symflex.equations.term_key` gives the term a report key names (0-based, as
    ``Structure.pruned`` holds them); other keys are returned unchanged."""
    m = _REPORT_KEY.match(key)
    if not m:
        return key
    i, j, r, term = m.groups()
    where = f"f{int(r) - 1}" if r else f"M{int(i) - 1},{int(j) - 1}"
    return f"{where}:{term}"


def equation_terms(eqs) -> list[Term]:
    """Every additive term of the mass matrix (upper triangle) and of the forcing."""
    import sympy as sp

    loads = set(eqs.loads)
    out = []
    M, f = eqs.mass_matrix, eqs.forcing
    for i in range(M.shape[0]):
        for j in range(i, M.shape[1]):
            if M[i, j] != 0:
                # the diagonal keeps M regular (a quasi-static mode has small inertia, but needs it)
                out += [Term(report_key(i, j, a), i, j, a, i == j) for a in sp.Add.make_args(M[i, j])]
    for i in range(f.shape[0]):
        if f[i] != 0:
            out += [Term(report_key(i, None, a), i, None, a, bool(a.free_symbols & loads))
                    for a in sp.Add.make_args(f[i])]
    return out


def term_values(prep: Prepared, eqs, terms, result, model) -> tuple[np.ndarray, list]:
    """Contributions of ``terms`` along ``result``: an array (entries, samples) and, per entry,
    (term index, row). Mass-matrix terms off the diagonal give two entries (rows i and j)."""

    from .pipeline import lower, parameter_vector
    entries = []
    for k, tm in enumerate(terms):
        entries.append((k, tm.row))
        if tm.col is not None and tm.col != tm.row:
            entries.append((k, tm.col))

    def probe(low, wdot):
        vals = []
        for k, row in entries:
            tm = terms[k]
            v = low(tm.expr)
            if tm.col is not None:
                v = v * wdot[tm.col if row == tm.row else tm.row]
            vals.append(v)
        return ca.vertcat(*vals)

    fn = lower(prep, {prep.structure: eqs}, probe={prep.parts[0].spec.name: probe}).functions["terms"]
    p = parameter_vector(prep, model.layout)
    N = len(result.t)
    nw = model.layout.n_w
    U = input_values(model, result.t, p).T
    Z = np.array(model.function("accel").map(N)(result.t.reshape(1, -1), result.x.T, ca.DM(p), U))
    V = np.array(fn.map(N)(result.t.reshape(1, -1), result.x.T, ca.DM(p), U, Z[:nw, :]))
    return V, entries


def choose(terms, V, entries, tol: float) -> tuple[set, list]:
    """Keys of the terms to drop and, per term, its largest relative contribution."""
    peak = np.abs(V).max(axis=1) if V.size else np.zeros(len(entries))
    rows = {}
    for (k, row), pk in zip(entries, peak):
        rows[row] = max(rows.get(row, 0.0), pk)
    rel = np.zeros(len(terms))
    for (k, row), pk in zip(entries, peak):
        rel[k] = max(rel[k], pk / rows[row] if rows[row] > 0 else 0.0)
    drop = {tm.key for k, tm in enumerate(terms) if not tm.load and rel[k] < tol}
    return drop, list(rel)


def pruned_prepared(prep: Prepared, keys) -> Prepared:
    """``prep`` with the terms ``keys`` removed from its equations (and its own content hash)."""
    part = prep.parts[0]
    st = replace(part.structure, pruned=frozenset(structure_key(k) for k in keys))
    return replace(prep, parts=(replace(part, structure=st),), digest=content_digest(prep.scene, [st]))


def perturbed(scene: Scene, result) -> Scene:
    """Other initial conditions: modal coordinates 1.2 times the scene's, or, if all are zero, mode 1 at a
    tenth of its largest excursion in the full run; a free frame also spins 10 % faster."""
    ini = scene.initial
    if any(ini.modes):
        modes = tuple(1.2 * m for m in ini.modes)
    else:
        names = list(result.layout.x)
        eta1 = result.x[:, names.index("eta_1")] if "eta_1" in names else np.zeros(1)
        modes = (0.1 * float(np.abs(eta1).max()) or 1e-3,)
    changes = {"modes": modes}
    if scene.motion.kind == "free":
        changes["angular_velocity"] = tuple(1.1 * w for w in ini.angular_velocity)
    return replace(scene, initial=replace(ini, **changes))


def output_errors(full, other) -> dict:
    """Per output: max |y_other - y_full| / max |y_full| (outputs that stay zero: absolute)."""
    out = {}
    for i, nm in enumerate(full.layout.y):
        ref = float(np.abs(full.y[:, i]).max())
        d = float(np.abs(other.y[:, i] - full.y[:, i]).max()) if np.all(np.isfinite(other.y[:, i])) else float("inf")
        out[nm] = d / ref if ref > 0 else d
    return out


def _samples(model, result, p):
    """(t, x, z, p) columns along the trajectory, z the consistent accelerations."""
    N = len(result.t)
    U = input_values(model, result.t, p).T
    Z = np.array(model.function("accel").map(N)(result.t.reshape(1, -1), result.x.T, ca.DM(p), U))
    return result.t, result.x, Z.T


def c_time_per_evaluation(b, samples, p, seconds: float = 0.2, key: str = "dae") -> float | None:
    """Seconds per call of the compiled function ``key`` (the DAE residual, or ``ode``: inputs t, x, z, p),
    timed by a small C program (no Python, no CasADi call overhead) that cycles through the trajectory's
    states ``samples = (t, X, Z)``; None without a C compiler."""
    import os
    import shutil
    import subprocess
    import tempfile

    from .codegen import CFLAGS
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        return None
    name = b.manifest.name
    fn = b.manifest.function(key)
    ins = [i for i in fn.inputs if i.size]
    outs = [o for o in fn.outputs if o.size]
    t, X, Z = samples
    S = min(len(t), 64)
    idx = np.linspace(0, len(t) - 1, S).astype(int)
    cols = {"t": t[idx, None], "x": X[idx], "z": Z[idx], "p": np.tile(p, (S, 1))}

    def arr(nm, a):
        return f"static const double {nm}_s[{S}][{a.shape[1]}] = {{" + ",".join(
            "{" + ",".join(repr(float(v)) for v in row) + "}" for row in a) + "};\n"
    src = ["#define _POSIX_C_SOURCE 199309L\n#include <stdio.h>\n#include <time.h>\n",
           f'#include "{name}_model.h"\n']
    src += [arr(i.name, cols[i.name]) for i in ins]
    src += [f"static double {o.name}_o[{o.size}];\n" for o in outs]
    call = f"{name}_eval_{key}(" + ", ".join([f"{i.name}_s[k % {S}]" for i in ins] + [f"{o.name}_o" for o in outs]) + ")"
    src.append(
        "static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); "
        "return ts.tv_sec + 1e-9 * ts.tv_nsec; }\n"
        "int main(void) {\n  long k, n = 1000; double t0, dt, best = 1e300, sum = 0; int r;\n"
        f"  for (;;) {{ t0 = now(); for (k = 0; k < n; ++k) {{ if ({call}) return 1; sum += {outs[0]['name']}_o[0]; }}\n"
        f"    dt = now() - t0; if (dt > {seconds / 5!r}) break; n *= 2; }}\n"
        f"  for (r = 0; r < 5; ++r) {{ t0 = now(); for (k = 0; k < n; ++k) {{ if ({call}) return 1; "
        f"sum += {outs[0]['name']}_o[0]; }}\n    dt = (now() - t0) / n; if (dt < best) best = dt; }}\n"
        '  printf("%.6e %g\\n", best, sum);\n  return 0;\n}\n')
    d = b.directory
    with tempfile.TemporaryDirectory() as tmp:
        drv, exe = Path(tmp) / "timing.c", Path(tmp) / "timing"
        drv.write_text("".join(src))
        cmd = [cc, *CFLAGS, b.manifest.opt_level_used or "-O2", "-I", str(d), str(drv), str(d / f"{name}.c"),
               str(d / f"{name}_model.c"), "-o", str(exe), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            log.warning("timing driver did not compile: %s", proc.stderr[-2000:])
            return None
        out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
        if out.returncode != 0:
            return None
        return float(out.stdout.split()[0])


def _instructions(b) -> int:
    return b.manifest.function("dae").instructions


def prune_scene(scene: Scene, tol: float = 1e-3, out: Path | None = None, cache: Path | None = None,
                progress=None) -> dict:
    """Everything ``symflex prune`` does, as one call; returns the report (also written to ``out``)."""
    from .latex import frame_context
    from .pipeline import parameter_vector
    if scene.jointed:
        raise ValueError("prune: jointed scenes are not supported yet (one body only)")
    if not 0 < tol < 1:
        raise ValueError(f"--tol: must be in (0, 1), got {tol:g}")
    say = progress or (lambda msg: None)
    prep = prepare(scene)
    b = build(prep, cache, say)
    say("simulating the full model")
    full = simulate_scene(prep, b)
    model = load_model(b)
    say("deriving and measuring every term along the motion")
    eqs = derive(prep)[prep.structure]
    terms = equation_terms(eqs)
    V, entries = term_values(prep, eqs, terms, full, model)
    keys, rel = choose(terms, V, entries, tol)
    prep2 = pruned_prepared(prep, keys)
    say(f"dropping {len(keys)} of {len(terms)} terms; building the pruned model")
    b2 = build(prep2, cache, say)
    pruned = simulate_scene(prep2, b2)
    eqs2 = derive(prep2)[prep2.structure]

    say("the perturbed scene")
    sc_p = perturbed(prep.scene, full)          # initial conditions are not in the hash: the builds serve
    full_p = simulate_scene(replace(prep, scene=sc_p), b)
    pruned_p = simulate_scene(replace(prep2, scene=sc_p), b2)

    p = parameter_vector(prep, model.layout)
    e_tuned, e_pert = output_errors(full, pruned), output_errors(full_p, pruned_p)
    err_t = max(e_tuned.values(), default=0.0)
    err_p = max(e_pert.values(), default=0.0)
    dropped = sorted(((terms[k], rel[k]) for k in range(len(terms)) if terms[k].key in keys),
                     key=lambda tr: -tr[1])
    names = [s.name for s in eqs.velocities]
    report = {
        "scene": scene.name, "tolerance": tol,
        "terms": {"total": len(terms), "dropped": len(keys), "kept": len(terms) - len(keys)},
        "dropped": [{"row": f"d/dt {names[tm.row]}", "entry": tm.key.split(":")[0], "term": str(tm.expr),
                     "relative_contribution": r} for tm, r in dropped],
        "operations": {"full": eqs.counts["total_ops"], "pruned": eqs2.counts["total_ops"]},
        "instructions_dae": {"full": _instructions(b), "pruned": _instructions(b2)},
        "time_per_evaluation_s": {"full": c_time_per_evaluation(b, _samples(model, full, p), p),
                                  "pruned": c_time_per_evaluation(b2, _samples(model, full, p), p)},
        "simulation_time_s": {"full": full.stats.get("wall_time_s"), "pruned": pruned.stats.get("wall_time_s")},
        "error": {"tuned": {"max": err_t, "within_tolerance": err_t <= tol, "outputs": e_tuned},
                  "perturbed": {"max": err_p, "within_tolerance": err_p <= tol, "outputs": e_pert,
                                "initial_modes": list(sc_p.initial.modes),
                                "initial_angular_velocity": list(sc_p.initial.angular_velocity)}},
        "builds": {"full": str(b.directory), "pruned": str(b2.directory)},
        "effects": prep.effects.to_dict() if prep.effects is not None else None,
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        from .latex import document
        ctx_full, ctx_pruned = frame_context(eqs), frame_context(eqs2)
        ctx_full["frame"] = f"{ctx_full['frame']} (full)"
        ctx_pruned["frame"] = f"{ctx_pruned['frame']} (pruned, tol {tol:g})"
        tex = document(scene.name, [ctx_full, ctx_pruned])
        files = {"json": out / "prune.json", "tex": out / "equations_pruned.tex"}
        write_atomic(files["tex"], tex)
        report["files"] = {k: str(v) for k, v in files.items()}
        write_atomic(files["json"], json.dumps(report, indent=2, sort_keys=True) + "\n")
    return report


def report_lines(r: dict, max_terms: int = 12) -> list[str]:
    """The report for people."""
    tol = r["tolerance"]
    lines = [f"terms: {r['terms']['dropped']} of {r['terms']['total']} dropped (contribution < {tol:g} "
             f"of the row's largest)"]
    for d in r["dropped"][:max_terms]:
        lines.append(f"  {d['row']:18s} {d['entry']:8s} {d['relative_contribution']:.2e}  {d['term']}")
    if len(r["dropped"]) > max_terms:
        lines.append(f"  ... {len(r['dropped']) - max_terms} more in prune.json")
    o, ins, tp = r["operations"], r["instructions_dae"], r["time_per_evaluation_s"]
    lines.append(f"operations (sympy count): {o['full']} -> {o['pruned']}")
    lines.append(f"instructions of the DAE residual: {ins['full']} -> {ins['pruned']}")
    if tp["full"] is not None and tp["pruned"] is not None:
        lines.append(f"time per evaluation of the DAE residual (C): {tp['full'] * 1e9:.0f} ns -> "
                     f"{tp['pruned'] * 1e9:.0f} ns")
    st = r["simulation_time_s"]
    lines.append(f"simulation: {st['full'] * 1e3:.1f} ms -> {st['pruned'] * 1e3:.1f} ms")
    for k in ("tuned", "perturbed"):
        e = r["error"][k]
        lines.append(f"error against the full model ({k} scene): {e['max']:.3g} "
                     f"({'within' if e['within_tolerance'] else 'NOT within'} the tolerance {tol:g})")
    return lines
