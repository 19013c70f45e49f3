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


def entry_name(i: int, j: int | None = None) -> str:
    """The one numbering of entries (1-based, in the order of the velocities w; the C state's velocity
    part has the same order): ``M_{i,j}`` of the mass matrix, ``f_{i}`` of the force vector. The prune
    report uses these names; the LaTeX writes them \\mathbb{M}_{i,j}, f_{i}."""
    return f"f_{{{i}}}" if j is None else f"M_{{{min(i, j)},{max(i, j)}}}"


def _cross(a, b):
    return sp.Matrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def force_groups(eqs) -> list:
    """The force vector of one body as named groups (name, LaTeX label, column, fixed effects):
    applied loads, transport terms (gyroscopic), eta-rate terms of the momenta, dT/deta (modal rows),
    stiffness; what is left (pruned equations) is 'other'."""
    st, n = eqs.structure, eqs.structure.n_modes
    w = sp.Matrix(eqs.velocities)
    nr = len(w) - n
    zero = {s: 0 for s in (list(eqs.v) + list(eqs.omega)) if s not in eqs.velocities}
    v, om = eqs.v.xreplace(zero), eqs.omega.xreplace(zero)
    kept = [a for a in range(3) if eqs.v[a] in eqs.velocities] + [3 + a for a in range(3) if eqs.omega[a] in eqs.velocities]
    f = eqs.forcing
    loads = set(eqs.loads)
    applied = f.applyfunc(lambda e: sp.Add(*[a for a in sp.Add.make_args(sp.expand(e)) if a.free_symbols & loads]))
    stiff_syms = {p for _, p in eqs.params if p.name.startswith(("K_", "K4_"))}
    stiff = f.applyfunc(lambda e: sp.Add(*[a for a in sp.Add.make_args(sp.expand(e)) if a.free_symbols & stiff_syms]))
    if "gyroscopic" in st.drop:
        transport = sp.zeros(len(w), 1)
    else:
        P, H = eqs.linear_momentum, eqs.angular_momentum
        full = list(-_cross(om, P)) + list(-_cross(om, H) - _cross(v, P))
        transport = sp.Matrix([full[k] for k in kept] + [0] * n)
    mom = eqs.mass_matrix * w
    rate = -(mom.jacobian(list(eqs.eta)) * sp.Matrix(eqs.etadot)) if n else sp.zeros(len(w), 1)
    rest = (f - applied - stiff - transport - rate).applyfunc(sp.expand)
    dT = sp.Matrix([0] * nr + list(rest[nr:, 0]))
    other = sp.Matrix(list(rest[:nr, 0]) + [0] * n)
    groups = [("applied", r"F^{\mathrm{app}}", applied, ()), ("transport", r"h^{\mathrm{tr}}", transport, ("gyroscopic",)),
              ("rate", r"h^{\dot\eta}", rate, ()), ("dTdeta", r"\partial_\eta T", dT, ()),
              ("stiffness", r"-K\eta", stiff, ())]
    if any(e != 0 for e in other):
        groups.append(("other", r"f^{\mathrm{rest}}", other, ()))
    return groups


GROUP_TITLES = {"applied": "applied loads $F, \\tau, Q$", "transport": "transport terms $-\\omega\\times P$, "
                "$-\\omega\\times H - v\\times P$", "rate": "$\\eta$-rate of the momenta, $-(\\partial p/\\partial\\eta)\\dot\\eta$",
                "dTdeta": "$\\partial T/\\partial\\eta$ (modal rows)", "stiffness": "stiffness $-K\\eta$",
                "other": "the rest (pruned equations)"}


def _modal_extra(eqs):
    """Effects of a dT/deta term beyond its invariant: omega^2 with J2 is the centrifugal softening,
    v omega with S the gyroscopic term v . (omega x S)."""
    om, v = set(eqs.omega), set(eqs.v)

    def extra(term):
        syms = term.free_symbols
        out = []
        if any(s.name.startswith("J2_") for s in syms) and len(syms & om) and not syms & set(eqs.etadot):
            out.append("centrifugal_softening")
        if syms & om and syms & v:
            out.append("gyroscopic")
        return tuple(out)
    return extra


_BLOCK = {"v": "v", "omega": r"\omega", "eta": r"\eta"}


def frame_context(eqs, cnames=None) -> dict:
    """Everything the template shows for one frame (computed here; the template only loops).

    ``cnames``: per velocity, its name in the compiled state (None where the velocity is not a state)."""
    from .latex_terms import collected_tex, effects_tex, glossary, glossary_row, split_by_effects, tex_chunks
    syms = set()
    for e in list(eqs.mass_matrix) + list(eqs.forcing) + [eqs.kinetic_energy]:
        syms |= e.free_symbols
    names = {s: latex_name(s.name) for s in syms | set(eqs.velocities)}
    w = [latex_name(s.name) for s in eqs.velocities]
    rows = [rf"\dot{{{x}}}" if not x.startswith(r"\dot") else rf"\ddot\eta_{{{x.split('{')[1]}" for x in w]
    M = eqs.mass_matrix
    n, nw = eqs.structure.n_modes, len(w)
    nr = nw - n
    nv = sum(1 for s in eqs.velocities if s in set(eqs.v))
    sets = {"v": range(nv), "omega": range(nv, nr), "eta": range(nr, nw)}
    blocks = []
    for a, b, title in [("v", "v", r"m I"), ("v", "omega", r"-[c(\eta)\times]"), ("v", "eta", r"S(\eta)"),
                        ("omega", "omega", r"J(\eta)"), ("omega", "eta", r"\Gamma(\eta)"), ("eta", "eta", r"M_e")]:
        ent = [{"i": i + 1, "j": j + 1, "tex": tex_chunks(M[i, j], names)} for i in sets[a] for j in sets[b]
               if (a != b or j >= i) and M[i, j] != 0]
        if len(sets[a]) and len(sets[b]):
            blocks.append({"name": rf"\mathbb{{M}}^{{({_BLOCK[a]}{_BLOCK[b]})}}", "formula": title,
                           "rows": f"{sets[a][0] + 1}--{sets[a][-1] + 1}",
                           "cols": f"{sets[b][0] + 1}--{sets[b][-1] + 1}", "entries": ent})
    rates = set(eqs.velocities)
    groups = force_groups(eqs)
    extra = _modal_extra(eqs)
    force = []
    for i in range(nw):
        parts = []
        for key, label, col, fixed in groups:
            if col[i] == 0:
                continue
            ex = (lambda t, fx=fixed: fx + extra(t)) if key == "dTdeta" else fixed
            parts.append({"label": label, "title": GROUP_TITLES[key],
                          "split": [{"effects": effects_tex(eff), "tex": collected_tex(part, rates, names)}
                                    for eff, part in split_by_effects(col[i], ex)]})
        force.append({"i": i + 1, "w": w[i], "parts": parts, "full": _tex(eqs.forcing[i], names),
                      "sum": " + ".join(rf"{p['label']}_{{{i + 1}}}" for p in parts) or "0"})
    cons = [{"a": _AX[a], "tex": _tex(eqs.constraint[k], names)} for k, a in enumerate(eqs.structure.constraint_axes)]
    numbering = [{"i": i + 1, "tex": w[i], "c": (cnames[i] if cnames and cnames[i] else "---").replace("_", r"\_")}
                 for i in range(nw)]
    gl = glossary(glossary_row(s.name, names[s]) for s in syms | set(eqs.velocities))
    mass = [{"i": i + 1, "j": j + 1, "tex": _tex(M[i, j], names)}
            for i in range(M.shape[0]) for j in range(i, M.shape[1]) if M[i, j] != 0]
    return {"frame": eqs.structure.frame, "n_modes": eqs.structure.n_modes, "w": w, "wdot": rows,
            "mass": mass, "blocks": blocks, "force": force, "constraint": cons, "counts": eqs.counts,
            "numbering": numbering, "glossary": gl, "dropped": sorted(eqs.structure.drop),
            "T": tex_chunks(sp.expand(eqs.kinetic_energy), names), "U": tex_chunks(sp.expand(eqs.strain_energy), names),
            "zero_mass": sum(1 for e in M if e == 0), "size": M.shape[0]}


def state_names(scene, prep, eqs, body: str) -> list:
    """Per velocity of a body's equations, its name in the compiled state (None if it is not a state)."""
    from types import SimpleNamespace

    from .system import coordinates, joints, name_prefix
    js = joints(scene)
    bodies = [SimpleNamespace(joint=js[pt.spec.name], prefix=name_prefix(scene, pt.spec.name),
                              n=pt.structure.n_modes, name=pt.spec.name) for pt in prep.parts]
    x_u = set(coordinates(bodies, scene.planar).x_u)
    pre = name_prefix(scene, body)
    return [pre + s.name if pre + s.name in x_u else None for s in eqs.velocities]


def render(scene: Scene, frames: list[str], progress=None) -> tuple[str, dict]:
    from .equations import derive
    from .pipeline import prepare
    from .validate import SceneError
    say = progress or (lambda msg: None)
    ctxs, system, skipped = [], None, []
    if scene.jointed:
        # one section per body structure, named by the bodies that share it, in each body's own frame
        from .latex_system import closed_form
        from .pipeline import derive as derive_parts
        prep = prepare(scene)
        say("forming the closed-form system equations")
        system = closed_form(prep)
        if not system["formed"]:
            say(f"closed-form system equations not formed: {system['reason']}")
        say("deriving the bodies' equations")
        eqs = derive_parts(prep)
        for st, e in eqs.items():
            names = [pt.spec.name for pt in prep.parts if pt.structure == st]
            cn = [state_names(prep.scene, prep, e, nm) for nm in names]
            ctx = frame_context(e, [" / ".join(c[i] for c in cn if c[i]) or None for i in range(len(e.velocities))])
            ctx["frame"] = f"{', '.join(names)} ({st.frame})"
            ctxs.append(ctx)
        frames = []
    for fr in frames:
        sc = scene if fr == scene.body.frame else replace(scene, bodies=(replace(scene.body, frame=fr),))
        say(f"deriving the {fr} frame")
        try:
            prep = prepare(sc)
        except SceneError as e:    # a frame that does not apply to this body: say why and go on
            if len(frames) == 1:
                raise
            log.warning("--frame all: skipping the %s frame: %s", fr, e)
            say(f"skipping the {fr} frame: {e}")
            skipped.append({"frame": fr.replace("_", r"\_"), "reason": str(e).replace("_", r"\_")})
            continue
        eqs = derive(prep.structure)
        ctxs.append(frame_context(eqs, state_names(prep.scene, prep, eqs, prep.parts[0].spec.name)))
    text = document(scene.name, ctxs, system, skipped)
    return text, {c["frame"]: c["counts"] for c in ctxs}


def document(scene_name: str, ctxs: list, system: dict | None = None, skipped=()) -> str:
    """The LaTeX document of frame contexts (:func:`frame_context`), the closed-form section
    (:mod:`symflex.latex_system`) and the frames skipped, with one glossary of every symbol."""
    from .latex_terms import glossary
    rows = [g for c in ctxs for g in c.get("glossary", [])] + (system.get("glossary", []) if system else [])
    return _env().get_template("equations.tex.j2").render(scene=scene_name, frames=ctxs, count_keys=COUNT_KEYS,
                                                          system=system, skipped=list(skipped), glossary=glossary(rows))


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
    if pdf and not shutil.which("pdflatex"):
        log.warning("no LaTeX engine found (pdflatex is not on PATH): wrote %s only", tex)
    if pdf and shutil.which("pdflatex"):
        with tempfile.TemporaryDirectory() as tmp:
            proc = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "-output-directory",
                                   tmp, str(tex.resolve())], capture_output=True, text=True, timeout=600)
            made = Path(tmp) / f"{tex.stem}.pdf"
            if proc.returncode == 0 and made.is_file():
                target = out / made.name
                write_atomic(target, made.read_bytes())
                files.append(target)
            else:
                log.warning("pdflatex failed; the .tex is still written: %s", proc.stdout[-1500:])
    return files, counts
