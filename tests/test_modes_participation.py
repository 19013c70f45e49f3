"""Modal participation: each body's share of a linearized mode's kinetic energy.

References computed here, not by symflex:
* two separate clamped-free beams, each on its own fixed joint to the ground, share no coordinate and
  no force: every mode is one beam's alone (share 1, the other 0), at that beam's own Euler-Bernoulli
  frequency f_k = b_k^2 sqrt(EI / (rho A L^4)) / 2 pi with b_k the roots of 1 + cos b cosh b = 0;
* on the two-link arm the shares of a mode partition its kinetic energy (every speed belongs to
  exactly one body), so they sum to one; and the hubs' shares vanish: a joint with no torque, no
  spring and no gravity leaves the linearized equation d/dt (M v)_joint = 0, so in a mode oscillating
  at omega != 0 the momentum conjugate to the joint speed, (M v)_joint, is zero, and with it the hub's
  share v_joint (M v)_joint (the energy of the hubs' rotation is counted with the links' modal rates).
"""

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from symflex.cli import main
from symflex.linearize import body_speeds, linear_modes
from symflex.pipeline import build, prepare
from symflex.run import load_model
from symflex.scene import load_scene, parse_scene

ROOT = Path(__file__).resolve().parent.parent
E, RHO, A, I = 7.0e10, 2700.0, 1.0e-4, 8.0e-10          # aluminium section
LENGTHS = {"short": 0.4, "long": 0.7}

TWO_BEAMS = """
name: two_separate_beams
planar: true
bodies:
""" + "".join(f"""  - name: {nm}
    beam: {{length: {L}, E: {E}, rho: {RHO}, A: {A}, I: {I}, ends: clamped-free, planes: [y], modes: 2}}
    joint: {{type: fixed, parent: ground, at: [0, {0.1 * k}, 0]}}
""" for k, (nm, L) in enumerate(LENGTHS.items())) + """simulation: {t_end: 0.1}
analysis: {frequencies: 4}
"""


def clamped_free_roots(n):
    g = lambda b: np.cos(b) + 1.0 / np.cosh(b)               # noqa: E731  (1 + cos b cosh b = 0)
    return np.array([brentq(g, (k + 0.3) * np.pi, (k + 0.8) * np.pi, xtol=1e-14) for k in range(n)])


def euler_bernoulli_hz(L, n):
    return clamped_free_roots(n) ** 2 * np.sqrt(E * I / (RHO * A * L ** 4)) / (2 * np.pi)


def test_the_reference_roots():
    assert clamped_free_roots(2) == pytest.approx([1.8751041, 4.6940911], rel=1e-7)


def test_separate_beams_each_own_their_modes(tmp_path, capsys):
    """Each mode is one beam's (share 1 to 1e-9) at that beam's Euler-Bernoulli frequency."""
    (tmp_path / "beams.yaml").write_text(TWO_BEAMS)
    assert main(["modes", str(tmp_path / "beams.yaml"), "--out", str(tmp_path / "out"), "-q"]) == 0
    printed = capsys.readouterr().out
    with open(tmp_path / "out" / "modes.csv") as fh:
        rows = list(csv.reader(fh))
    head, rows = rows[0], rows[1:]
    assert head == ["mode", "frequency_hz", "damping_ratio", "dominant_body", "share", "share_short", "share_long"]
    assert len(rows) == 4
    seen = {nm: [] for nm in LENGTHS}
    for r in rows:
        f, body, share = float(r[1]), r[3], float(r[4])
        shares = dict(zip(LENGTHS, map(float, r[5:])))
        assert body in LENGTHS and share == pytest.approx(1.0, abs=1e-9), r
        assert shares[body] == share and all(abs(v) < 1e-9 for nm, v in shares.items() if nm != body), r
        seen[body].append(f)
        assert f"{body} 100.0%" in printed
    for nm, L in LENGTHS.items():
        ref = euler_bernoulli_hz(L, 2)
        rel = np.abs(np.array(seen[nm]) / ref - 1)
        print(f"{nm} (L = {L} m): system {seen[nm]} Hz, Euler-Bernoulli {ref} Hz, relative error {rel}")
        assert len(seen[nm]) == 2 and np.all(rel < 1e-6), (seen[nm], ref)
    print(printed)


def test_two_link_arm_shares_partition_each_modes_energy():
    scene = load_scene(ROOT / "examples" / "two_link_arm.yaml")
    prep = prepare(scene)
    b = build(prep)
    lay = load_model(b).layout
    speeds = body_speeds(scene, lay)
    assert sorted(i for idx in speeds.values() for i in idx) == list(range(lay.n_w))   # each speed once
    m = linear_modes(prep, b)
    assert m.bodies == tuple(bd.name for bd in scene.bodies)
    assert m.shares.shape == (m.frequencies_hz.size, len(m.bodies)) and m.frequencies_hz.size > 0
    for k, f in enumerate(m.frequencies_hz):
        body, share = m.dominant(k)
        print(f"mode {k + 1}: {f:.6g} Hz, dominant {body} {share:.4f}, shares "
              + ", ".join(f"{nm} {v:.4f}" for nm, v in zip(m.bodies, m.shares[k])))
        assert m.shares[k].sum() == pytest.approx(1.0, abs=1e-12)
        assert abs(m.shares[k, m.bodies.index("hub1")]) < 1e-9 and abs(m.shares[k, m.bodies.index("hub2")]) < 1e-9
        assert m.shares[k, m.bodies.index("payload")] == 0.0                   # no speeds of its own
        assert body in ("link1", "link2")
