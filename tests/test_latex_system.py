"""`symflex equations` for jointed scenes: the closed-form system equations in joint and modal coordinates
(symflex.symbolic_system, Lagrange's equations of the tree's kinetic energy formed in sympy) against the
composed model (symflex.assembly: Kane's velocity projection of the per-body equations, assembled in
CasADi), and the document's numbering, groups and skipped frames."""

import logging
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from symflex import symbolic_system
from symflex.equations import term_key
from symflex.latex import render
from symflex.pipeline import derive, lower, parameter_vector, prepare
from symflex.prune import equation_terms, report_key, structure_key
from symflex.scene import load_scene
from symflex.symbolic_system import NotFormed, form_system

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
TOL = 1e-12     # the closed form and the compiled model agree to round-off (issue 11)


def _call(fn, t, x, p, u):
    args = (t, x, p, u) if fn.n_in() == 4 else (t, x, p)
    return [np.array(o) for o in fn(*args)] if fn.n_out() > 1 else np.array(fn(*args))


class Symbolic:
    """The closed-form equations as numeric functions of the compiled model's t, x, p and inputs."""

    def __init__(self, se, layout, scene):
        self.se, self.lay = se, layout
        self.controls = [sp.Symbol(i.name, real=True) for i in getattr(scene, "inputs", ())]
        tsub = se.time_substitutions()
        f = se.force().xreplace(tsub)
        phi, Phi = se.constraint.xreplace(tsub), se.constraint_jacobian.xreplace(tsub)
        self.xs = [sp.Symbol(n, real=True) for n in layout.x]
        self.ps = [sp.Symbol(n, real=True) for n in layout.p]
        args = [se.time] + self.xs + self.ps + self.controls
        # every symbol of the closed form must be a state, parameter-vector entry (by its C name) or input
        free = set().union(*(e.free_symbols for e in list(se.mass_matrix) + list(f) + list(phi) + list(Phi)))
        assert free <= set(args), free - set(args)
        # evaluated through a plain tree walk into CasADi SX (symflex.lower; faster than lambdify here)
        import casadi as ca

        from symflex.lower import Lowering
        t, x = ca.SX.sym("t"), ca.SX.sym("x", len(self.xs))
        pp, uu = ca.SX.sym("p", len(self.ps)), ca.SX.sym("u", len(self.controls))
        env = {se.time: t, **{s: x[i] for i, s in enumerate(self.xs)}, **{s: pp[i] for i, s in enumerate(self.ps)},
               **{s: uu[i] for i, s in enumerate(self.controls)}}
        low = Lowering(env)
        self.fn = ca.Function("closed_form", [t, x, pp, uu], [low(se.mass_matrix), low(f), low(phi), low(Phi)])
        # the compiled velocities of the closed form's coordinates, in its order
        self.iu = [layout.x.index(c.u.name) - layout.n_q for c in se.coordinates]

    def __call__(self, t, x, p, u):
        M, f, phi, Phi = (np.array(o) for o in self.fn(t, x, p, u))
        return M, f.ravel(), phi.ravel(), Phi


def _states(lay, rng, k=4):
    for _ in range(k):
        x = rng.uniform(-1.5, 1.5, len(lay.x))
        x[[i for i, n in enumerate(lay.x) if ".eta_" in n]] *= 0.02     # modal amplitudes of a few cm
        yield float(rng.uniform(0.0, 1.2)), x


def _compare(scene_file, assemblies=("inline", "composed")):
    sc = load_scene(EX / scene_file)
    prep = prepare(sc)
    se = form_system(prep)
    worst = 0.0
    for asm in assemblies:
        prep_a = replace(prep, scene=replace(prep.scene, assembly=asm))
        model = lower(prep_a, derive(prep_a))
        lay = model.layout
        p = parameter_vector(prep_a, lay)
        sym = Symbolic(se, lay, sc)
        rng = np.random.default_rng(11)
        for t, x in _states(lay, rng):
            u = rng.uniform(-0.5, 0.5, len(sym.controls))
            M = _call(model.functions["mass"], t, x, p, u)
            f = _call(model.functions["force"], t, x, p, u).ravel()
            Ms, fs, phis, Phis = sym(t, x, p, u)
            iu = sym.iu
            assert len(iu) == lay.n_w
            eM = np.abs(M[np.ix_(iu, iu)] - Ms).max() / np.abs(M).max()
            ef = np.abs(f[iu] - fs).max() / np.abs(f).max()
            assert eM <= TOL and ef <= TOL, (asm, t, eM, ef)
            worst = max(worst, eM, ef)
            if sc.loops:
                phi, _, B = _call(model.functions["loops"], t, x, p, u)
                assert np.abs(phi.ravel() - phis).max() <= TOL * max(1.0, np.abs(phis).max())
                assert np.abs(B[:, iu] - Phis).max() <= TOL * np.abs(Phis).max()
    return se, worst


def test_two_link_arm_closed_form_is_the_composed_model():
    """De Luca & Siciliano's arm: M(theta, eta) and B tau - h - K eta (Lagrange, sympy) against the compiled
    model's mass and force functions, inlined and composed, at random states, to 1e-12 relative."""
    se, worst = _compare("two_link_arm.yaml")
    kinds = [c.kind for c in se.coordinates]
    assert kinds.count("joint") == 2 and kinds.count("mode") == 4
    assert se.input_matrix.shape == (6, 1) and sum(se.input_matrix) == 1
    # the stiffness acts on the modal rows only, and the joints' rows of h vanish at rest
    assert all(se.stiffness[i] == 0 for i, k in enumerate(kinds) if k == "joint")
    rest = {c.u: 0 for c in se.coordinates}
    assert all(sp.expand(e.xreplace(rest)) == 0 for e in se.quadratic)
    print(f"two-link arm: closed form vs compiled, worst relative difference {worst:.2e}")


def test_slider_crank_tree_equations_and_loop_jacobian():
    """The flexible slider-crank: the spanning tree's equations with the prescribed crank s(t) = omega t,
    and the loop constraint phi and its Jacobian Phi_q against the compiled loops function."""
    se, worst = _compare("flexible_slider_crank.yaml")
    assert len(se.prescribed) == 1 and se.constraint.shape == (2, 1) and len(se.multipliers) == 2
    print(f"slider-crank: closed form vs compiled, worst relative difference {worst:.2e}")


def test_too_large_or_unsupported_falls_back_and_says_so(monkeypatch, caplog):
    sc = load_scene(EX / "flexible_slider_crank.yaml")
    monkeypatch.setattr(symbolic_system, "SIZE_LIMIT", 10)
    with pytest.raises(NotFormed, match=r"5 generalized speeds x 3 bodies = 15 is above the bound 10"):
        form_system(prepare(sc))
    with caplog.at_level(logging.WARNING, logger="symflex.latex_system"):
        text, counts = render(sc, [])
    assert "The closed-form system equations are not formed: 5 generalized speeds" in text
    assert any("not formed" in r.message for r in caplog.records)
    assert set(counts) == {"crank (attached)", "rod (attached)", "slider (attached)"}   # the per-body sections
    with pytest.raises(NotFormed, match="one-body scene"):
        form_system(prepare(load_scene(EX / "two_mass.yaml")))


def test_document_numbering_is_the_prune_reports():
    """Every term prune names (M_{i,j}, f_{i}, 1-based) sits in the LaTeX entry of the same number, and the
    report key maps back to the structure's own key."""
    sc = load_scene(EX / "two_mass.yaml")
    eqs = derive(prepare(sc))[prepare(sc).structure]
    text, _ = render(sc, [sc.body.frame])
    for tm in equation_terms(eqs):
        entry = tm.key.split(":")[0]
        assert structure_key(tm.key) == term_key("", tm.row, tm.col, tm.expr)
        if tm.col is not None:
            i, j = map(int, re.fullmatch(r"M_\{(\d+),(\d+)\}", entry).groups())
            assert (i, j) == (tm.row + 1, tm.col + 1) and f"\\mathbb{{M}}_{{{i},{j}}} = " in text
        else:
            i = int(re.fullmatch(r"f_\{(\d+)\}", entry).group(1))
            assert i == tm.row + 1 and f"\\texttt{{f\\_\\{{{i}\\}}}}" in text
    assert report_key(0, 3, sp.Symbol("m")) == "M_{1,4}:m"
    # the numbering table gives the C state names of the velocities
    assert r"\texttt{omega\_z}" in text and r"\texttt{etadot\_1}" in text


def test_force_groups_effects_and_frame_all_skipping():
    """The spin-up beam: the named force groups sum to the force vector and name the effects producing their
    terms; it has geometric stiffening, which needs the attached or centroidal frame, so --frame all shows
    those two and says why the others are skipped."""
    from symflex.latex import force_groups
    sc = load_scene(EX / "spin_up_beam.yaml")
    prep = prepare(sc)
    eqs = derive(prep)[prep.structure]
    groups = force_groups(eqs)
    total = sum((g[2] for g in groups), sp.zeros(eqs.forcing.shape[0], 1))
    assert all(sp.expand(e) == 0 for e in total - eqs.forcing)
    assert "other" not in [g[0] for g in groups]
    text, counts = render(sc, ["attached", "centroidal", "buckens", "free_modes"])
    for effect in ("gyroscopic", "centrifugal\\_softening", "inertia\\_variation", "rigid\\_coupling",
                   "geometric\\_stiffening"):
        assert f"\\texttt{{{effect}}}" in text
    assert "Glossary" in text and "modal stiffness" in text and "N/m" in text
    assert list(counts) == ["attached", "centroidal"]
    assert "Frames skipped" in text
    for fr in ("buckens", "free_modes"):
        tex = fr.replace("_", "\\_")
        assert re.search(re.escape(f"\\item {tex}: bodies[0].frame: {tex}: ") + ".*needs frame attached or centroidal",
                         text), fr


@pytest.mark.slow
@pytest.mark.parametrize("scene_file", ["two_link_arm.yaml", "flexible_slider_crank.yaml"])
def test_closed_form_against_the_compiled_library(scene_file):
    """The same comparison against the built shared library's mass and force functions (casadi.external)."""
    from symflex.pipeline import build
    from symflex.run import load_model
    sc = load_scene(EX / scene_file)
    prep = prepare(sc)
    se = form_system(prep)
    model = load_model(build(prep))
    lay = model.layout
    p = parameter_vector(prep, lay)
    sym = Symbolic(se, lay, sc)
    rng = np.random.default_rng(3)
    for t, x in _states(lay, rng, 6):
        u = rng.uniform(-0.5, 0.5, len(sym.controls))
        M = _call(model.function("mass"), t, x, p, u)
        f = _call(model.function("force"), t, x, p, u).ravel()
        Ms, fs, _, _ = sym(t, x, p, u)
        iu = sym.iu
        assert np.abs(M[np.ix_(iu, iu)] - Ms).max() <= TOL * np.abs(M).max()
        assert np.abs(f[iu] - fs).max() <= TOL * np.abs(f).max()
