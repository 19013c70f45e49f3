"""Generated code: strict compilation, determinism, symbol prefixes, and three evaluations that agree.

sympy (the derivation), CasADi SX (the lowering) and the compiled C library
must give the same mass matrix and force vector at random states to 1e-12.
"""

import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from symflex.codegen import CFLAGS
from symflex.equations import derive
from symflex.pipeline import lower
from symflex.pipeline import build, generate, parameter_vector, prepare
from symflex.run import load_model
from symflex.scene import load_scene, parse_scene

ROOT = Path(__file__).resolve().parent.parent
GCC = shutil.which("gcc") or shutil.which("cc")

PRESCRIBED = """
name: hub_beam
parameters: {Ts: 2.0, Os: 3.0}
bodies:
  - name: beam
    beam: {length: 1.0, E: 7.0e+10, rho: 2700, A: 1.0e-4, I: 8.0e-10, ends: clamped-free, planes: [y, z], modes: 2}
    frame: attached
    damping_ratio: 0.01
motion:
  type: prescribed
  position: [0, 0, "0.1*sin(t)"]
  axis: [0, 0, 1]
  angle: "piecewise(t < Ts, Os/Ts*(t^2/2), Os*(t - Ts/2))"
gravity: [0, 0, -9.81]
loads:
  - {type: force, point: tip, frame: body, value: [0, "0.1*cos(3*t)", 0]}
outputs:
  tip_y: {kind: deflection, point: tip, component: y}
  hub_torque: {kind: reaction_torque, component: z}
  energy: {kind: energy}
"""

TISSERAND = """
name: tri_tisserand
bodies:
  - name: tri
    lumped:
      masses: [1.0, 2.0, 1.5, 0.7]
      positions: [[0, 0, 0], [1, 0, 0], [0.2, 0.9, 0], [0.3, 0.3, 0.8]]
      springs: [[0, 1, 100], [1, 2, 120], [2, 0, 90], [0, 3, 80], [1, 3, 70], [2, 3, 60]]
    frame: tisserand
gravity: [0, -1, 0]
initial: {angular_velocity: [0.3, 1.0, 2.0], modes: [0.01, 0.0, 0.02]}
outputs:
  h: {kind: constraint_residual}
simulation: {t_end: 1.0}
"""


def _scenes():
    return {
        "two_mass": load_scene(ROOT / "examples" / "two_mass.yaml"),
        "free_beam": load_scene(ROOT / "examples" / "free_beam.yaml"),
        "hub_beam": parse_scene(PRESCRIBED, "."),
        "tri_tisserand": parse_scene(TISSERAND, "."),
    }


@pytest.fixture(scope="module", params=["two_mass", "free_beam", "hub_beam", "tri_tisserand"])
def built(request):
    sc = _scenes()[request.param]
    prep = prepare(sc)
    eqs = derive(prep.structure)
    model = lower(prep, {prep.structure: eqs})
    b = build(prep)
    return sc, prep, eqs, model, b


def _random_state(prep, layout, rng):
    x = rng.normal(scale=0.3, size=len(layout.x))
    for i, nm in enumerate(layout.x):
        if nm.startswith("eta_"):
            x[i] *= 0.05
        if nm == "quat_w":
            x[i] += 1.0
    if layout.kind == "free3d":
        q = x[3:7]
        x[3:7] = q / np.linalg.norm(q)
    return x


def test_compiled_sx_and_sympy_agree(built):
    sc, prep, eqs, model, b = built
    lib = load_model(b)
    lay = lib.layout
    p = parameter_vector(prep, lay)
    rng = np.random.default_rng(1)
    for _ in range(3):
        x = _random_state(prep, lay, rng)
        t = float(rng.uniform(0, 3))
        for key in ("mass", "force", "outputs", "accel"):
            if not lay.y and key == "outputs":
                continue
            a = np.array(model.functions[key](t, x, p, []))
            c = np.array(lib.function(key)(t, x, p, []))
            scale = max(np.abs(a).max(), 1e-300)
            assert np.abs(a - c).max() <= 1e-12 * scale, (sc.name, key)
        if lay.kind in ("free3d", "planar") and not any(sc.gravity) and not sc.loads:
            # the sympy equations themselves, no loads: substitute numbers
            vals = {s: prep.entries[nm] for nm, s in eqs.params}
            xs = dict(zip(lay.x, x))
            for s in list(eqs.v) + list(eqs.omega) + list(eqs.eta) + list(eqs.etadot):
                vals[s] = xs.get(s.name, 0.0)
            for s in eqs.loads:
                vals[s] = 0.0
            Msym = np.array(eqs.mass_matrix.subs(vals), dtype=float)
            fsym = np.array(eqs.forcing.subs(vals), dtype=float).ravel()
            Mc = np.array(lib.function("mass")(t, x, p, []))
            fc = np.array(lib.function("force")(t, x, p, [])).ravel()
            assert np.abs(Msym - Mc).max() <= 1e-12 * np.abs(Mc).max()
            assert np.abs(fsym - fc).max() <= 1e-12 * max(np.abs(fc).max(), 1.0)


def test_dae_residual_vanishes_at_consistent_accelerations(built):
    sc, prep, eqs, model, b = built
    lib = load_model(b)
    p = parameter_vector(prep, lib.layout)
    x = _random_state(prep, lib.layout, np.random.default_rng(2))
    z = lib.consistent_z(0.3, x, p)
    alg = np.array(lib.function("dae")(0.3, x, z, p, np.zeros(0))[1]).ravel()
    f = np.array(lib.function("force")(0.3, x, p, [])).ravel()
    assert np.abs(alg).max() <= 1e-10 * max(np.abs(f).max(), 1.0)


def test_exported_symbols_are_prefixed(built):
    sc, prep, eqs, model, b = built
    nm = shutil.which("nm")
    if not nm:
        pytest.skip("nm not installed")
    out = subprocess.run([nm, "-D", "--defined-only", str(b.library)], capture_output=True, text=True).stdout
    syms = [line.split()[-1] for line in out.splitlines() if " T " in line]
    assert syms
    bad = [s for s in syms if not (s.startswith(sc.name + "_") or s.startswith("jac_" + sc.name + "_"))
           and not s.startswith("_")]
    assert not bad, bad


def test_generation_is_deterministic(tmp_path):
    sc = _scenes()["free_beam"]
    prep = prepare(sc)
    b1, _, _ = generate(prep, tmp_path / "a")
    b2, _, _ = generate(prep, tmp_path / "b")
    for f in b1.sources + ("manifest.json",):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f


def casadi_pin() -> str | None:
    """The exact CasADi version pyproject.toml pins (``casadi==X``), or None."""
    import re
    import tomllib
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pins = [m.group(1) for d in deps if (m := re.fullmatch(r"\s*casadi\s*==\s*([0-9][0-9a-zA-Z.]*)\s*", d))]
    return pins[0] if pins else None


@pytest.mark.parametrize("example", ["two_mass", "free_beam"])
def test_committed_generated_code_is_current(example, tmp_path):
    """generated/<example> is what `symflex generate examples/<example>.yaml --out generated/<example>` writes.

    CasADi's code generator writes the C, so the bytes depend on its version: pyproject.toml pins the
    version generated/ was made with, and with that version installed the regenerated files must be
    identical. With another version installed (outside the pin) only the pin is checked."""
    import json
    committed = ROOT / "generated" / example
    man = json.loads((committed / "manifest.json").read_text())
    assert casadi_pin() == man["casadi"], \
        f"pyproject.toml must pin casadi=={man['casadi']}, the version generated/{example} was made with"
    if man["casadi"] != ca.__version__:
        return
    prep = prepare(load_scene(ROOT / "examples" / f"{example}.yaml"))
    bundle, _, _ = generate(prep, tmp_path)
    assert bundle.sources
    for f in bundle.sources + ("manifest.json",):
        assert (tmp_path / f).read_bytes() == (committed / f).read_bytes(), f"{f} differs: regenerate generated/"


@pytest.mark.skipif(GCC is None, reason="no C compiler")
def test_c_driver_runs_without_python(tmp_path):
    """A plain C program links the generated sources and evaluates the model: no Python, no CasADi."""
    sc = _scenes()["two_mass"]
    prep = prepare(sc)
    bundle, _, _ = generate(prep, tmp_path)
    lay = load_model(build(prep)).layout
    p = parameter_vector(prep, lay)
    x = np.linspace(0.1, 0.8, len(lay.x))
    driver = tmp_path / "driver.c"
    driver.write_text(
        '#include <stdio.h>\n#include "two_mass_model.h"\n'
        "int main(void) {\n"
        f"  double t = 0.25, x[TWO_MASS_NX] = {{{', '.join(repr(float(v)) for v in x)}}};\n"
        f"  double p[TWO_MASS_NP] = {{{', '.join(repr(float(v)) for v in p)}}};\n"
        "  double xdot[TWO_MASS_NX]; int i;\n"
        "  if (two_mass_eval_ode(&t, x, p, xdot)) return 1;\n"
        '  for (i = 0; i < TWO_MASS_NX; ++i) printf("%.17g\\n", xdot[i]);\n'
        "  return 0;\n}\n")
    exe = tmp_path / "driver"
    cmd = [GCC, *CFLAGS, "-O1", "-I", str(tmp_path), str(driver), str(tmp_path / "two_mass.c"),
           str(tmp_path / "two_mass_model.c"), "-o", str(exe), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True, env={}).stdout
    c_xdot = np.array([float(v) for v in out.split()])
    model = load_model(build(prep))
    py_xdot = np.array(model.function("ode")(0.25, x, np.zeros(0), p, np.zeros(0))[0]).ravel()
    np.testing.assert_allclose(c_xdot, py_xdot, rtol=1e-13, atol=1e-15)


@pytest.mark.skipif(GCC is None, reason="no C compiler")
def test_c_rk4_integrate_runs_without_python(tmp_path):
    """`symflex generate --values` and the library's integration loop, called from a plain C program, give
    the trajectory of ``rk`` (the scene's p and x0 from <name>_values.h)."""
    from symflex.cli import main
    from symflex.run import simulate_scene
    from symflex.simulate import Options
    assert main(["generate", str(ROOT / "examples" / "two_mass.yaml"), "--out", str(tmp_path), "--values",
                 "-q"]) == 0
    prep = prepare(_scenes()["two_mass"])
    ref = simulate_scene(prep, build(prep), Options("rk", rk_steps=4))
    h = float(ref.t[1] - ref.t[0]) / 4
    n_out = len(ref.t) - 1
    driver = tmp_path / "integrate.c"
    driver.write_text(
        '#include <stdio.h>\n#include "two_mass_values.h"\n'
        f"static double out[{n_out}][TWO_MASS_NX];\n"
        "int main(void) {\n  int i;\n"
        f"  if (two_mass_rk4_integrate(two_mass_x0_scene, {float(ref.t[0])!r}, {h!r}, {4 * n_out}L, 4L, "
        "two_mass_p_scene, &out[0][0])) return 1;\n"
        f'  for (i = 0; i < TWO_MASS_NX; ++i) printf("%.17g\\n", out[{n_out - 1}][i]);\n'
        "  return 0;\n}\n")
    exe = tmp_path / "integrate"
    cmd = [GCC, *CFLAGS, "-O2", "-I", str(tmp_path), str(driver), str(tmp_path / "two_mass.c"),
           str(tmp_path / "two_mass_model.c"), "-o", str(exe), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True, env={}).stdout
    x_end = np.array([float(v) for v in out.split()])
    np.testing.assert_allclose(x_end, ref.x[-1], rtol=1e-12, atol=1e-14)


def test_unchanged_structure_reuses_the_build(tmp_path):
    """Changing numbers (stiffness, mass) keeps the code; changing the structure (outputs) rebuilds."""
    text = (ROOT / "examples" / "two_mass.yaml").read_text()
    p1 = prepare(parse_scene(text, "."))
    p2 = prepare(parse_scene(text.replace("400.0", "900.0").replace("2.0]", "3.0]"), "."))
    p3 = prepare(parse_scene(text.replace("  energy: {kind: energy}\n", ""), "."))
    assert p1.digest == p2.digest
    assert p1.digest != p3.digest
    b1 = build(p1, tmp_path)
    b2 = build(p2, tmp_path)
    assert not b1.reused and b2.reused and b1.library == b2.library
