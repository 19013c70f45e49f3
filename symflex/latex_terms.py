"""Pieces of `symflex equations` shared by the per-body and the closed-form sections: the effect that
produces a term, terms collected by their velocity products, and the glossary of every symbol.

Every additive term of the equations is linear in one invariant entry (T is linear in the invariants),
so the invariant group a term carries names the effect that produces it (docs/effects.md):
S, alpha: ``rigid_coupling``; J1, J2: ``inertia_variation``; G: ``coriolis_coupling``; S2, J2g and the
fourth-order groups: ``geometric_stiffening``; C: ``damping``; g: ``gravity``. Terms with m, c0, J0
only are the rigid body's own.
"""

from __future__ import annotations

import re

import sympy as sp

GROUP_EFFECT = {"S": "rigid_coupling", "alpha": "rigid_coupling", "J1": "inertia_variation",
                "J2": "inertia_variation", "G": "coriolis_coupling", "S2": "geometric_stiffening",
                "J2g": "geometric_stiffening", "S4": "geometric_stiffening", "J3": "geometric_stiffening",
                "J4": "geometric_stiffening", "G3": "geometric_stiffening", "Me2": "geometric_stiffening",
                "K4": "geometric_stiffening", "C": "damping", "g": "gravity"}
RIGID = "rigid body"
MODAL_MASS = "modal mass"
JOINT_POINT = "joint-point deformation"   # a joint or loop point moving with its body's modes (u, th)

_UNITS = {"m": "kg", "c0": "kg m", "S": "kg", "J0": "kg m$^2$", "J1": "kg m", "J2": "kg", "J2g": "kg",
          "alpha": "kg m", "G": "kg", "Me": "kg", "K": "N/m", "S2": "kg/m", "S4": "kg/m$^3$", "J3": "kg/m",
          "J4": "kg/m$^2$", "G3": "kg/m", "Me2": "kg/m$^2$", "K4": "N/m$^3$", "C": "N s/m", "g": "m/s$^2$"}
_DEFS = {"m": "total mass, $\\int dm$", "c0": "first moment of the undeformed body, $\\int r\\,dm$ (component)",
         "S": "first moment of mode $i$, $\\int \\psi_i\\,dm$ (component)",
         "J0": "inertia tensor of the undeformed body about the origin (entry)",
         "J1": "first-order change of the inertia tensor with $\\eta_i$ (entry)",
         "J2": "second-order change of the inertia tensor with $\\eta_i\\eta_j$ (entry)",
         "J2g": "geometric part of $J^2$ from the second-order shapes (entry)",
         "alpha": "coupling of rotation and mode $i$, $\\int r\\times\\psi_i\\,dm$ (component)",
         "G": "gyroscopic coupling of modes $i$, $j$, $\\int \\psi_i\\times\\psi_j\\,dm$ (component)",
         "Me": "modal mass, $\\int \\psi_i\\cdot\\psi_j\\,dm$", "K": "modal stiffness (strain energy of the shapes)",
         "S2": "first moment of the second-order shape $ij$", "S4": "fourth-order first moment (docs/stiffening.md)",
         "J3": "third-order inertia change (docs/stiffening.md)", "J4": "fourth-order inertia change",
         "G3": "second-order gyroscopic coupling", "Me2": "second-order modal mass", "K4": "quartic modal stiffness",
         "C": "modal damping matrix", "g": "gravity, inertial components"}
_STATE = [(r"^v_(\w)$", "velocity of the frame origin, body components", "m/s"),
          (r"^omega_(\w)$", "angular velocity of the frame, body components", "rad/s"),
          (r"^eta_(\d+)$", "modal coordinate (amplitude of mode shape $i$)", "m"),
          (r"^etadot_(\d+)$", "modal rate", "m/s"),
          (r"^F_(\w)$", "applied force on the body, body components", "N"),
          (r"^tau_(\w)$", "applied torque about the frame origin, body components", "N m"),
          (r"^Q_(\d+)$", "modal force", "N")]


def base_name(name: str) -> str:
    """A parameter or state name without its body (and point) prefix."""
    return name.rsplit(".", 1)[-1]


def symbol_group(name: str) -> str:
    """The invariant group of a parameter name (``m``, ``S``, ``J2g``, ...), ``point`` for a material point's
    entry, or '' for anything else."""
    b = base_name(name)
    if name.count(".") >= 2 and re.match(r"^(r|u\d+|th\d+)_\w$", b):
        return "point"
    head = b.split("_")[0]
    return head if head in _UNITS else ""


def term_effects(term, extra=()) -> tuple:
    """The effects (and 'rigid body' / 'joint-point deformation') producing one additive term."""
    out = set(extra)
    groups = {symbol_group(s.name) for s in term.free_symbols}
    out |= {GROUP_EFFECT[g] for g in groups if g in GROUP_EFFECT}
    if "point" in groups and any(base_name(s.name)[:1] in "ut" for s in term.free_symbols
                                 if symbol_group(s.name) == "point"):
        out.add(JOINT_POINT)
    if not out:
        out.add(MODAL_MASS if "Me" in groups else RIGID)
    return tuple(sorted(out))


def split_by_effects(expr, extra=()) -> list:
    """``expr`` (expanded) split into (effects, partial sum) by the effects producing each term; ``extra``:
    effects every term carries, or a function term -> such effects."""
    parts = {}
    for a in sp.Add.make_args(sp.expand(expr)):
        if a != 0:
            parts.setdefault(term_effects(a, extra(a) if callable(extra) else extra), []).append(a)
    return [(k, sp.Add(*v)) for k, v in sorted(parts.items())]


CHUNK = 10   # terms (or collected groups) per displayed line group: breqn fails on very tall equations


def tex_chunks(expr, names, per: int = CHUNK) -> list:
    """LaTeX of a sum in pieces of at most ``per`` terms (each piece one display)."""
    args = list(sp.Add.make_args(expr)) if isinstance(expr, sp.Add) else [expr]
    return _pieces([sp.latex(a, symbol_names=names) for a in args], per)


def collected_tex(expr, rates, names, per: int = CHUNK) -> list:
    """LaTeX of ``expr`` with its terms collected by their products of the symbols ``rates``, in pieces of
    at most ``per`` groups."""
    groups = {}
    for a in sp.Add.make_args(sp.expand(expr)):
        if a == 0:
            continue
        mono, rest = sp.Integer(1), []
        for fac in sp.Mul.make_args(a):
            base = fac.base if isinstance(fac, sp.Pow) else fac
            if base in rates:
                mono = mono * fac
            else:
                rest.append(fac)
        groups.setdefault(mono, []).append(sp.Mul(*rest))
    if not groups:
        return ["0"]
    parts = []
    for mono, coeffs in sorted(groups.items(), key=lambda kv: sp.default_sort_key(kv[0])):
        if len(coeffs) == 1 or len(coeffs) > _PAREN:   # long coefficients term by term: breqn breaks only between
            parts += [sp.latex(c * mono, symbol_names=names) for c in coeffs]
        else:
            m = "" if mono == 1 else " " + sp.latex(mono, symbol_names=names)
            parts.append(rf"\left({sp.latex(sp.Add(*coeffs), symbol_names=names)}\right){m}")
    return _pieces(parts, per)


_PAREN = 4   # a coefficient of more terms is written term by term
_WIDTH = 1200   # characters of LaTeX per display at most


def _pieces(parts, per) -> list:
    out, cur = [], []
    for t in parts:
        if cur and (len(cur) >= per or sum(map(len, cur)) + len(t) > _WIDTH):
            out.append(cur)
            cur = []
        cur.append(t)
    out.append(cur)
    res = []
    for k, c in enumerate(out):
        t = " + ".join(c).replace("+ -", "- ")
        res.append(t if k == 0 or t.startswith("-") else "+ " + t)
    return res


def effects_tex(effects) -> str:
    return ", ".join(e if e in (RIGID, JOINT_POINT, MODAL_MASS) else rf"\texttt{{{e.replace('_', chr(92) + '_')}}}"
                     for e in effects)


def glossary_row(name: str, tex: str) -> dict | None:
    """(symbol, definition, unit) of one per-body symbol name of :mod:`symflex.equations`, or None."""
    g = symbol_group(name)
    if g in _DEFS:
        return {"tex": tex, "definition": _DEFS[g], "unit": _UNITS[g], "name": name}
    for pat, d, u in _STATE:
        if re.match(pat, base_name(name)):
            return {"tex": tex, "definition": d, "unit": u, "name": name}
    return None


def glossary(rows) -> list:
    """Rows de-duplicated by their LaTeX and sorted by it."""
    seen = {}
    for r in rows:
        if r is not None and r["tex"] not in seen:
            seen[r["tex"]] = r
    return sorted(seen.values(), key=lambda r: r["tex"])
