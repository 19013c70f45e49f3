"""The PDF of `symflex equations`: the document compiles with pdflatex and its first page is not blank
(rendered with poppler's pdftoppm). Needs TeX Live (Debian: texlive-latex-base, texlive-latex-extra) and
poppler-utils; .ci/run installs them where apt-get is available."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from symflex.cli import main
from symflex.latex import write_equations
from symflex.scene import load_scene

EX = Path(__file__).resolve().parent.parent / "examples"
needs_tex = pytest.mark.skipif(shutil.which("pdflatex") is None or shutil.which("pdftoppm") is None,
                               reason="pdflatex (texlive-latex-base, texlive-latex-extra) or pdftoppm "
                                      "(poppler-utils) is not installed")


def first_page_ink(pdf: Path, tmp: Path) -> float:
    """The fraction of dark pixels of the PDF's first page, rendered in gray at 40 dpi."""
    subprocess.run(["pdftoppm", "-gray", "-r", "40", "-f", "1", "-l", "1", str(pdf), str(tmp / "page")],
                   check=True, capture_output=True)
    pgm = next(tmp.glob("page*.pgm")).read_bytes()
    # binary PGM: "P5\n<w> <h>\n<max>\n" then w*h bytes
    head = pgm.split(b"\n", 3)
    assert head[0] == b"P5"
    w, h = map(int, head[1].split())
    img = np.frombuffer(head[3][:w * h], dtype=np.uint8).reshape(h, w)
    return float((img < 128).mean())


@needs_tex
def test_pdf_compiles_and_its_first_page_has_text(tmp_path):
    files, _ = write_equations(load_scene(EX / "two_mass.yaml"), None, tmp_path)
    pdf = [f for f in files if f.suffix == ".pdf"]
    assert pdf, "pdflatex did not produce the PDF"
    ink = first_page_ink(pdf[0], tmp_path)
    # a page of text and formulas inks a few percent of its pixels; a blank page none
    assert 0.005 < ink < 0.5, ink


@needs_tex
@pytest.mark.slow
def test_pdf_of_the_closed_form_arm(tmp_path):
    files, _ = write_equations(load_scene(EX / "two_link_arm.yaml"), None, tmp_path)
    pdf = [f for f in files if f.suffix == ".pdf"]
    assert pdf and first_page_ink(pdf[0], tmp_path) > 0.005


def test_cli_says_when_no_latex_engine_is_found(tmp_path, capsys, monkeypatch):
    real = shutil.which
    monkeypatch.setattr(shutil, "which", lambda cmd, *a, **k: None if cmd == "pdflatex" else real(cmd, *a, **k))
    assert main(["equations", str(EX / "two_mass.yaml"), "--out", str(tmp_path), "-q"]) == 0
    out = capsys.readouterr().out
    assert "no LaTeX engine found" in out and "texlive-latex-base" in out
    assert not list(tmp_path.glob("*.pdf")) and list(tmp_path.glob("*.tex"))
