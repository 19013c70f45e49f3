"""The O(N) articulated-body recursion (symflex.recursive) against the assembled form.

At random states both explicit forms of the same model give (udot, lambda): the recursion never
forms M; the assembled form builds M = sum J^T M_b J and the KKT matrix and solves it by QR. An
independent reference is the 40-digit solution of the assembled (M, f) (mpmath). A backward-stable
solve of a system with condition number kappa errs by up to about kappa * eps; the chains' mass
matrices have kappa ~ 1e6 (4 links) to ~ 3e8 (14 links), so the bound is 1e-12 relative to the
largest acceleration where kappa <= 1e7, and 1e-10 beyond (the recursion is measured there against
the exact solution, which it meets more closely than the QR does).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from symflex.initial import initial_state
from symflex.pipeline import derive, lower, parameter_vector, prepare
from symflex.scene import load_scene, parse_scene

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_chain_build import chain_text  # noqa: E402

TREE = """
name: tree
planar: true
gravity: [0, -9.81, 0]
bodies:
  - name: hub
    rigid: {mass: 2.0, inertia: [0, 0, 0.05], points: {left: [0, 0.2, 0], right: [0, -0.2, 0]}}
    joint: {type: revolute, parent: ground, axis: [0, 0, 1], drive: force, value: "0.5*sin(3*t)", q0: 0.2}
  - name: left
    beam: {length: 0.8, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y], modes: 3}
    joint: {type: revolute, parent: hub, at: left, axis: [0, 0, 1], q0: 1.2}
  - name: right
    beam: {length: 0.5, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 1.0e-9, ends: clamped-free, planes: [y], modes: 2}
    joint: {type: revolute, parent: hub, at: right, axis: [0, 0, 1], q0: -1.0}
outputs: {energy: {kind: energy}}
"""


def _scene(name):
    if name.startswith("chain"):
        return parse_scene(chain_text(int(name[5:]), "composed"), ".")
    if name == "tree":
        return parse_scene(TREE, ".")
    return load_scene(ROOT / "examples" / f"{name}.yaml")


def _exact(M, f):
    import mpmath as mp
    mp.mp.dps = 40
    return np.array(mp.lu_solve(mp.matrix(M.tolist()), mp.matrix(f.tolist())).tolist(), dtype=float).ravel()


@pytest.mark.parametrize("name", ["chain2", "chain4", "chain14", "tree", "spacecraft_appendages",
                                  "flexible_slider_crank", "flexible_four_bar"])
def test_recursion_solves_the_assembled_system(name):
    prep = prepare(_scene(name))
    eqs = derive(prep)
    rec, asm = lower(prep, eqs, explicit="recursive"), lower(prep, eqs, explicit="assembled")
    p = parameter_vector(prep, asm.layout)
    rng = np.random.default_rng(1)
    x0 = initial_state(asm.layout, prep.scene)
    nu = asm.layout.n_w
    for _ in range(3):
        x = x0 + 0.1 * rng.normal(size=len(x0))
        t = float(rng.uniform(0, 1))
        za = np.array(asm.functions["accel"](t, x, p, [])).ravel()
        zr = np.array(rec.functions["accel"](t, x, p, [])).ravel()
        M = np.array(asm.functions["mass"](t, x, p, []))
        kappa = np.linalg.cond(M)
        bound = 1e-12 if kappa <= 1e7 else 1e-10
        scale = np.abs(za[:nu]).max()
        if asm.layout.n_lambda:        # loops: the KKT solution of both forms
            assert np.abs(zr - za).max() <= bound * np.abs(za).max()
        else:                          # against the exact solution of the assembled system
            ref = _exact(M, np.array(asm.functions["force"](t, x, p, [])).ravel())
            assert np.abs(zr[:nu] - ref).max() <= bound * scale, (kappa, np.abs(zr[:nu] - ref).max() / scale)
        # the explicit form's state derivative is the recursion's too
        xr = np.array(rec.functions["ode"](t, x, [], p, [])[0]).ravel()
        assert np.abs(xr[len(x) - nu:] - zr[:nu]).max() == 0.0


def test_the_recursion_is_linear_in_the_number_of_links():
    """Operations of the recursive explicit form per link stay constant (O(N), not O(N^3))."""
    counts = {}
    for n in (4, 8, 16):
        prep = prepare(parse_scene(chain_text(n, "composed"), "."))
        counts[n] = lower(prep, derive(prep), explicit="recursive").functions["accel"].expand().n_instructions()
    per_8, per_16 = (counts[8] - counts[4]) / 4, (counts[16] - counts[8]) / 8
    assert abs(per_16 - per_8) <= 0.02 * per_8, counts


@pytest.mark.parametrize("name", ["chain4", "tree", "flexible_slider_crank", "spacecraft_appendages"])
def test_recursive_residual_is_the_assembled_residual(name):
    """The DAE residual by the recursive Newton-Euler passes equals M udot + B^T lambda - f assembled."""
    prep = prepare(_scene(name))
    eqs = derive(prep)
    rec, asm = lower(prep, eqs, explicit="recursive"), lower(prep, eqs, explicit="assembled")
    p = parameter_vector(prep, asm.layout)
    rng = np.random.default_rng(2)
    x0 = initial_state(asm.layout, prep.scene)
    for _ in range(3):
        x = x0 + 0.1 * rng.normal(size=len(x0))
        z = rng.normal(size=len(asm.layout.z))
        ra = [np.array(v).ravel() for v in asm.functions["dae"](0.4, x, z, p, [])[:2]]
        rr = [np.array(v).ravel() for v in rec.functions["dae"](0.4, x, z, p, [])[:2]]
        for a, r in zip(ra, rr):
            assert np.abs(a - r).max() <= 1e-12 * max(np.abs(a).max(), 1.0)
