"""`symflex equations`: the LaTeX of the simplified equations, per frame and side by side."""

import re
import shutil
from pathlib import Path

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
