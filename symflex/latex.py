"""LaTeX of the simplified equations, per frame choice, from a jinja2 template."""

from __future__ import annotations

import logging
import re
import shutil
import subprocess
import tempfile
from dataclasses import replace
from pathlib import Path

import sympy as sp

from .codegen import _env, write_atomic
from .frames import FRAMES
from .scene import Scene

log = logging.getLogger(__name__)

_AX = "xyz"


def latex_name(name: str) -> str:
    """LaTeX for a symbol name of :mod:`symflex.equations`."""
    rules = [
        (r"^m$", lambda m: "m"),
        (r"^c0_(\w)$", lambda m: rf"c_{{0{m[1]}}}"),
        (r"^S_(\w)_(\d+)$", lambda m: rf"S_{{{m[2]},{m[1]}}}"),
        (r"^J0_(\w\w)$", lambda m: rf"J^{{0}}_{{{m[1]}}}"),
        (r"^J1_(\d+)_(\w\w)$", lambda m: rf"J^{{1,{m[1]}}}_{{{m[2]}}}"),
        (r"^J2_(\d+)_(\d+)_(\w\w)$", lambda m: rf"J^{{2,{m[1]}{m[2]}}}_{{{m[3]}}}"),
        (r"^J2g_(\d+)_(\d+)_(\w\w)$", lambda m: rf"J^{{2g,{m[1]}{m[2]}}}_{{{m[3]}}}"),
        (r"^S2_(\d+)_(\d+)_(\w)$", lambda m: rf"S^{{2}}_{{{m[1]}{m[2]},{m[3]}}}"),
        (r"^S4_(\d+)_(\d+)_(\d+)_(\d+)_(\w)$", lambda m: rf"S^{{4}}_{{{m[1]}{m[2]}{m[3]}{m[4]},{m[5]}}}"),
        (r"^J3_(\d+)_(\d+)_(\d+)_(\w\w)$", lambda m: rf"J^{{3,{m[1]}{m[2]}{m[3]}}}_{{{m[4]}}}"),
        (r"^J4_(\d+)_(\d+)_(\d+)_(\d+)_(\w\w)$", lambda m: rf"J^{{4,{m[1]}{m[2]}{m[3]}{m[4]}}}_{{{m[5]}}}"),
        (r"^G3_(\d+)_(\d+)_(\d+)_(\w)$", lambda m: rf"G^{{3}}_{{{m[1]}{m[2]}{m[3]},{m[4]}}}"),
        (r"^Me2_(\d+)_(\d+)_(\d+)_(\d+)$", lambda m: rf"M^{{2}}_{{{m[1]}{m[2]},{m[3]}{m[4]}}}"),
        (r"^K4_(\d+)_(\d+)_(\d+)_(\d+)$", lambda m: rf"K^{{4}}_{{{m[1]}{m[2]}{m[3]}{m[4]}}}"),
        (r"^alpha_(\w)_(\d+)$", lambda m: rf"\alpha_{{{m[2]},{m[1]}}}"),
        (r"^G_(\d+)_(\d+)_(\w)$", lambda m: rf"G_{{{m[1]}{m[2]},{m[3]}}}"),
        (r"^Me_(\d+)_(\d+)$", lambda m: rf"M_{{{m[1]}{m[2]}}}"),
        (r"^K_(\d+)_(\d+)$", lambda m: rf"K_{{{m[1]}{m[2]}}}"),
        (r"^omega_(\w)$", lambda m: rf"\omega_{{{m[1]}}}"),
        (r"^tau_(\w)$", lambda m: rf"\tau_{{{m[1]}}}"),
        (r"^eta_(\d+)$", lambda m: rf"\eta_{{{m[1]}}}"),
        (r"^etadot_(\d+)$", lambda m: rf"\dot\eta_{{{m[1]}}}"),
    ]
    for pat, f in rules:
        mm = re.match(pat, name)
        if mm:
            return f(mm)
    return name


def _tex(e, names) -> str:
    return sp.latex(e, symbol_names=names)


def frame_context(eqs) -> dict:
    """Everything the template shows for one frame (computed here; the template only loops)."""
    syms = set()
    for e in list(eqs.mass_matrix) + list(eqs.forcing) + [eqs.kinetic_energy]:
        syms |= e.free_symbols
    names = {s: latex_name(s.name) for s in syms}
    w = [latex_name(s.name) for s in eqs.velocities]
    rows = [rf"\dot{{{x}}}" if not x.startswith(r"\dot") else rf"\ddot\eta_{{{x.split('{')[1]}" for x in w]
    M = eqs.mass_matrix
    mass = [{"i": i + 1, "j": j + 1, "tex": _tex(M[i, j], names)}
            for i in range(M.shape[0]) for j in range(i, M.shape[1]) if M[i, j] != 0]
    force = [{"w": w[i], "tex": _tex(eqs.forcing[i], names)} for i in range(len(w))]
    cons = [{"a": _AX[a], "tex": _tex(eqs.constraint[k], names)} for k, a in enumerate(eqs.structure.constraint_axes)]
    return {"frame": eqs.structure.frame, "n_modes": eqs.structure.n_modes, "w": w, "wdot": rows,
            "mass": mass, "force": force, "constraint": cons, "counts": eqs.counts,
            "T": _tex(eqs.kinetic_energy, names), "U": _tex(eqs.strain_energy, names),
            "zero_mass": sum(1 for e in M if e == 0), "size": M.shape[0]}


def render(scene: Scene, frames: list[str], progress=None) -> tuple[str, dict]:
    from .equations import derive
    from .pipeline import prepare
    say = progress or (lambda msg: None)
    ctxs = []
    if scene.jointed:
        # one section per body structure, named by the bodies that share it, in each body's own frame
        from .pipeline import derive as derive_parts
        prep = prepare(scene)
        say("deriving the bodies' equations")
        eqs = derive_parts(prep)
        for st, e in eqs.items():
            names = [pt.spec.name for pt in prep.parts if pt.structure == st]
            ctx = frame_context(e)
            ctx["frame"] = f"{', '.join(names)} ({st.frame})"
            ctxs.append(ctx)
        frames = []
    for fr in frames:
        sc = scene if fr == scene.body.frame else replace(scene, bodies=(replace(scene.body, frame=fr),))
        say(f"deriving the {fr} frame")
        prep = prepare(sc)
        ctxs.append(frame_context(derive(prep.structure)))
    text = _env().get_template("equations.tex.j2").render(scene=scene.name, frames=ctxs, count_keys=COUNT_KEYS)
    return text, {c["frame"]: c["counts"] for c in ctxs}


COUNT_KEYS = ["mass_matrix_nonzeros", "mass_matrix_ops", "forcing_ops", "constraint_ops", "total_ops", "parameters"]


def counts_table(counts: dict) -> str:
    """A plain-text table of operation counts, frames side by side."""
    frames = list(counts)
    wd = [max(12, len(f) + 2) for f in frames]
    lines = ["quantity".ljust(22) + "".join(f.rjust(w) for f, w in zip(frames, wd))]
    for k in COUNT_KEYS:
        lines.append(k.replace("_", " ").ljust(22) + "".join(str(counts[f][k]).rjust(w) for f, w in zip(frames, wd)))
    return "\n".join(lines)


def write_equations(scene: Scene, frame: str | None, out: Path, pdf: bool = True,
                    progress=None) -> tuple[list[Path], dict]:
    frame = frame or scene.body.frame
    if scene.jointed and frame != scene.body.frame:
        raise ValueError(f"--frame: a scene of jointed bodies shows each body in its own frame "
                         f"(bodies[i].frame); leave --frame out, got {frame!r}")
    if frame != "all" and frame not in FRAMES:
        raise ValueError(f"--frame: must be one of {', '.join(FRAMES)} or all, got {frame!r}")
    frames = list(FRAMES) if frame == "all" else [frame]
    text, counts = render(scene, frames, progress)
    out = Path(out)
    tex = out / f"equations_{frame}.tex"
    write_atomic(tex, text)
    files = [tex]
    if pdf and shutil.which("pdflatex"):
        with tempfile.TemporaryDirectory() as tmp:
            proc = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "-output-directory",
                                   tmp, str(tex.resolve())], capture_output=True, text=True)
            made = Path(tmp) / f"{tex.stem}.pdf"
            if proc.returncode == 0 and made.is_file():
                target = out / made.name
                write_atomic(target, made.read_bytes())
                files.append(target)
            else:
                log.warning("pdflatex failed; the .tex is still written: %s", proc.stdout[-1500:])
    return files, counts
