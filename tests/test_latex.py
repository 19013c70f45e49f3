"""`symflex equations`: the LaTeX of the simplified equations, per frame and side by side."""

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from symflex.cli import main
from symflex.equations import derive
from symflex.frames import FRAMES
from symflex.latex import latex_name, render, write_equations
from symflex.pipeline import prepare
from symflex.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent


def test_all_frames_side_by_side_with_their_counts():
    sc = load_scene(ROOT / "examples" / "two_mass.yaml")
    text, counts = render(sc, list(FRAMES))
    assert list(counts) == list(FRAMES)
    header = re.search(r"quantity(.*?)\\\\ \\hline", text).group(1)
    assert [h.strip().replace("\\_", "_") for h in header.split("&")[1:]] == list(FRAMES)
    for fr in FRAMES:
        assert f"\\section*{{Frame: {fr.replace('_', chr(92) + '_')}" in text
    # the counts in the table are those of an independent derivation per frame
    from dataclasses import replace
    for fr in FRAMES:
        s2 = replace(sc, bodies=(replace(sc.body, frame=fr),))
        eqs = derive(prepare(s2).structure)
        assert counts[fr] == eqs.counts
    # Buckens drops terms the attached frame has
    assert counts["buckens"]["total_ops"] < counts["attached"]["total_ops"]


def test_every_mass_matrix_entry_is_rendered():
    sc = load_scene(ROOT / "examples" / "free_beam.yaml")
    eqs = derive(prepare(sc).structure)
    text, _ = render(sc, [sc.body.frame])
    M = eqs.mass_matrix
    n_upper = sum(1 for i in range(M.shape[0]) for j in range(i, M.shape[1]) if M[i, j] != 0)
    assert text.count("\\mathbb{M}_{") == n_upper
    assert text.count("f_{") == M.shape[0]


def test_symbol_names():
    assert latex_name("J2_1_2_xy") == "J^{2,12}_{xy}"
    assert latex_name("etadot_3") == r"\dot\eta_{3}"
    assert latex_name("alpha_z_2") == r"\alpha_{2,z}"
    assert sp.latex(sp.Symbol("G_1_2_z"), symbol_names={sp.Symbol("G_1_2_z"): latex_name("G_1_2_z")}) == "G_{12,z}"


def test_cli_writes_tex_and_pdf_when_latex_is_installed(tmp_path, capsys):
    assert main(["equations", str(ROOT / "examples" / "two_mass.yaml"), "--frame", "all", "--out", str(tmp_path),
                 "-q"]) == 0
    out = capsys.readouterr().out
    assert "total ops" in out
    tex = tmp_path / "equations_all.tex"
    assert tex.is_file() and tex.read_text().startswith("% Simplified equations")
    if shutil.which("pdflatex"):
        assert (tmp_path / "equations_all.pdf").is_file()


def test_unknown_frame_is_rejected(tmp_path):
    sc = load_scene(ROOT / "examples" / "two_mass.yaml")
    with pytest.raises(ValueError, match="--frame"):
        write_equations(sc, "mean_axes", tmp_path)
    assert not any(tmp_path.iterdir())


def test_jointed_scene_shows_each_body_structure(tmp_path):
    """A scene of jointed bodies gets one section per body structure, named by its bodies, with the
    flexible rod's modal rows and the rigid bodies' rows."""
    scene = load_scene(ROOT / "examples" / "flexible_slider_crank.yaml")
    files, counts = write_equations(scene, None, tmp_path, pdf=False)
    text = files[0].read_text()
    assert set(counts) == {"crank (attached)", "rod (attached)", "slider (attached)"}
    assert counts["rod (attached)"]["mass_matrix_nonzeros"] > counts["slider (attached)"]["mass_matrix_nonzeros"]
    assert "rod (attached) (3 modes)" in text and r"\eta_{3}" in text
    with pytest.raises(ValueError, match="each body in its own frame"):
        write_equations(scene, "buckens", tmp_path, pdf=False)


# ---------------------------------------------------------------------------
# The rendered LaTeX, read back and evaluated, against the two masses' own mechanics
# ---------------------------------------------------------------------------
_TOKEN = re.compile(r"\s*(\\frac|\\left\(|\\right\)|[{}+\-]|\d+(?:\.\d+)?|"
                    r"(?:\\dot\\eta|\\omega|\\tau|\\eta|[A-Za-z])(?:\^\{[^}]*\}(?=_))?(?:_\{[^}]*\}|_[A-Za-z0-9])?|\^\{\d+\})")


def _tokens(tex):
    toks, pos = [], 0
    tex = tex.strip()
    while pos < len(tex):
        m = _TOKEN.match(tex, pos)
        assert m and m.end() > pos, f"unexpected LaTeX at {tex[pos:pos + 30]!r}"
        toks.append(m.group(1))
        pos = m.end()
    return toks


def evaluate_tex(tex, values):
    """The value of a rendered expression (sums, products, \\frac, \\left( \\right), integer powers)
    with ``values`` mapping each LaTeX symbol (e.g. ``J^{2,11}_{zz}``, ``\\dot\\eta_{1}``) to a number."""
    toks = _tokens(tex)
    k = [0]

    def peek():
        return toks[k[0]] if k[0] < len(toks) else None

    def take(expected=None):
        t = toks[k[0]]
        assert expected is None or t == expected, (expected, t, tex)
        k[0] += 1
        return t

    def power(x):
        if peek() and peek().startswith("^{"):
            return x ** int(take()[2:-1])
        return x

    def factor():
        t = take()
        if t == r"\frac":
            take("{"); a = expr(); take("}"); take("{"); b = expr(); take("}")  # noqa: E702
            return a / b
        if t == r"\left(":
            a = expr(); take(r"\right)")  # noqa: E702
            return power(a)
        if t[0].isdigit():
            return power(float(t))
        assert t in values, f"unknown symbol {t!r} in {tex!r}"
        return power(values[t])

    def term():
        x = factor()
        while peek() not in (None, "+", "-", "}", r"\right)"):
            x *= factor()
        return x

    def expr():
        sign = -1.0 if peek() == "-" else 1.0
        if peek() in ("+", "-"):
            take()
        x = sign * term()
        while peek() in ("+", "-"):
            x += (1.0 if take() == "+" else -1.0) * term()
        return x

    out = expr()
    assert peek() is None, tex
    return out


def _equations(text, frame):
    """{lhs: rhs} of the dmath* blocks in one frame's section."""
    sec = text.split(f"\\section*{{Frame: {frame}")[1].split("\\section*")[0]
    return dict(m.groups() for m in re.finditer(r"\\begin\{dmath\*\}\n(.*?) = (.*?)\n\\end\{dmath\*\}", sec, re.S))


@pytest.mark.parametrize("frame", ["attached", "centroidal", "buckens"])
def test_rendered_equations_are_the_two_masses_mechanics(frame):
    """The LaTeX of the two-mass scene, parsed and evaluated at a random state, against T, U, the mass
    matrix and Kane's equations of the two particles, written out here.

    Particles m_a = 1, m_b = 2 at x = 0 and 1 (attached) or about their centre of mass (centroidal,
    buckens), spring k = 400 between them. The one elastic mode is the stretch with the centre of mass
    fixed and modal mass m = 3 kg: psi_a = -2 s e_x / sqrt 2, psi_b = s e_x / sqrt 2 (the sign s is the
    body's convention). A particle at rho_i = r_i + psi_i eta moves with V_i = v + omega e_z x rho_i +
    psi_i etadot (body components); with P_i = dV_i/dw, w = (v_x, v_y, omega_z, etadot),
    M = sum m_i P_i^T P_i, and Kane's equations M wdot = f give
    f = Q - sum m_i P_i^T (omega e_z x psi_i etadot + omega e_z x V_i), Q = (F_x, F_y, tau_z, Q_1 - dU/deta).
    """
    sc = load_scene(ROOT / "examples" / "two_mass.yaml")
    from dataclasses import replace
    sc = replace(sc, bodies=(replace(sc.body, frame=frame),))
    text, _ = render(sc, [frame])
    eqs = _equations(text, frame.replace("_", "\\_"))

    mass, k = np.array([1.0, 2.0]), 400.0
    r = np.array([[0.0, 0.0], [1.0, 0.0]])
    if frame != "attached":
        r = r - mass @ r / mass.sum()
    prep = prepare(sc)
    np.testing.assert_allclose(prep.body.nodes[:, :2], r, atol=1e-14)     # the frame's origin (a convention)
    s = np.sign(prep.body.modes[0, 1, 0])
    psi = s * np.array([[-2.0, 0.0], [1.0, 0.0]]) / np.sqrt(2.0)
    np.testing.assert_allclose(prep.body.modes[0, :, :2], psi, atol=1e-12)

    rng = np.random.default_rng(5)
    vx, vy, om, eta, etad, Fx, Fy, tau, Q1 = rng.normal(size=9)
    # the invariants by their definitions (docs/theory.md section 2), summed over the two particles
    J0 = mass @ (r ** 2).sum(1)
    J1 = mass @ (2 * (r * psi).sum(1))
    J2 = mass @ (psi ** 2).sum(1)
    stretch = (psi[1, 0] - psi[0, 0])
    values = {"m": mass.sum(), "c_{0x}": mass @ r[:, 0], "c_{0y}": mass @ r[:, 1], "J^{0}_{zz}": J0,
              "J^{1,1}_{zz}": J1, "J^{2,11}_{zz}": J2, "M_{11}": mass @ (psi ** 2).sum(1),
              "K_{11}": k * stretch ** 2, "S_{1x}": mass @ psi[:, 0], "v_x": vx, "v_y": vy, r"\omega_{z}": om,
              r"\eta_{1}": eta, r"\dot\eta_{1}": etad, "F_x": Fx, "F_y": Fy, r"\tau_{z}": tau, "Q_1": Q1}

    def cross_z(a, vec):      # (a e_z) x vec, planar
        return a * np.array([-vec[1], vec[0]])
    rho = r + psi * eta
    V = [np.array([vx, vy]) + cross_z(om, rho[i]) + psi[i] * etad for i in range(2)]
    P = [np.column_stack([np.eye(2), [-rho[i][1], rho[i][0]], psi[i]]) for i in range(2)]
    T = 0.5 * sum(mass[i] * V[i] @ V[i] for i in range(2))
    U = 0.5 * k * (stretch * eta) ** 2
    M = sum(mass[i] * P[i].T @ P[i] for i in range(2))
    Q = np.array([Fx, Fy, tau, Q1 - k * stretch ** 2 * eta])
    f = Q - sum(mass[i] * P[i].T @ (cross_z(om, psi[i] * etad) + cross_z(om, V[i])) for i in range(2))

    assert evaluate_tex(eqs["T"], values) == pytest.approx(T, rel=1e-12)
    assert evaluate_tex(eqs["U"], values) == pytest.approx(U, rel=1e-12)
    rendered = {(int(a), int(b)): tex for key, tex in eqs.items()
                if (mm := re.fullmatch(r"\\mathbb\{M\}_\{(\d+),(\d+)\}", key)) for a, b in [mm.groups()]}
    for i in range(4):
        for j in range(i, 4):
            got = evaluate_tex(rendered[(i + 1, j + 1)], values) if (i + 1, j + 1) in rendered else 0.0
            assert got == pytest.approx(M[i, j], rel=1e-12, abs=1e-12), (i, j)
    rows = ["v_x", "v_y", r"\omega_{z}", r"\dot\eta_{1}"]
    for i, w in enumerate(rows):
        assert evaluate_tex(eqs[f"f_{{{w}}}"], values) == pytest.approx(f[i], rel=1e-12, abs=1e-12), w
