"""The IDAS driver that ``symflex generate`` writes in C (templates/idas.{h,c}.j2, CMakeLists.txt.j2,
pc.j2), built by CMake against Debian's SUNDIALS 6.4 and run from plain C programs with no Python:

* it reproduces ``symflex run`` (CasADi's IDAS on the same residual) to 1e-6 on a loop-closed DAE
  (the flexible slider-crank), a prescribed spin-up (the spin-up beam) and a stiff one (the spinning
  rod of tests/test_hard_cases.py, axial modes 150 to 750 times faster than its bending);
* its Jacobian wrapper against central differences of the compiled residual, its dense mass matrix
  against CasADi's, its z0 against symflex's consistent accelerations and multipliers;
* the installed library through its pkg-config file; a library without an analytic Jacobian refuses
  with a message that says what to change;
* the closed-loop example examples/embedding/ (the two-link arm under PD control of joint 1 through
  the input tau1): the work of the held torque equals the change of the scene's energy output, the
  vibration dies out, the tip comes to the rigid-arm position of its joint angles, and the loop agrees
  with symflex's Python feedback loop.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symflex.pipeline import build, generate, parameter_vector, prepare
from symflex.run import consistent_x0, load_model, simulate_scene
from symflex.scene import load_scene, parse_scene
from symflex.simulate import Options, evaluate_outputs, integrate

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from sundials_probe import sundials_missing  # noqa: E402
CMAKE = shutil.which("cmake")
CC = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]


def _sundials_missing() -> str | None:
    return "cmake not installed" if not CMAKE else sundials_missing()


pytestmark = pytest.mark.skipif(_sundials_missing() is not None, reason=str(_sundials_missing()))

# A generic program: reads rtol, atol, p, x0, t0 and the output times from a file, integrates, prints
# x at every output time, then z0, J = d(ode, alg)/d(x, z) and the dense M at (t0, x0, z0).
DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "@N@_idas.h"
#define N (@U@_NX + @U@_NZ)
static double J[N * N], M[@U@_NW * @U@_NW];
int main(int argc, char **argv) {
  double rtol, atol, p[@U@_NP > 0 ? @U@_NP : 1], x0[@U@_NX], x[@U@_NX], z0[@U@_NZ > 0 ? @U@_NZ : 1], t0, t;
  long nt, k;
  int i, rc;
  @N@_idas *s;
  FILE *in = argc > 1 ? fopen(argv[1], "r") : NULL;
  if (!in || fscanf(in, "%lf %lf", &rtol, &atol) != 2) return 2;
  for (i = 0; i < @U@_NP; ++i) if (fscanf(in, "%lf", &p[i]) != 1) return 2;
  for (i = 0; i < @U@_NX; ++i) if (fscanf(in, "%lf", &x0[i]) != 1) return 2;
  if (fscanf(in, "%lf %ld", &t0, &nt) != 2) return 2;
  if ((rc = @N@_idas_create(&s, rtol, atol, p))) { printf("create %d %s\n", rc, @N@_idas_strerror(rc)); return 3; }
  if ((rc = @N@_idas_init(s, t0, x0, NULL)) || (rc = @N@_idas_get_z(s, z0))) {
    fprintf(stderr, "init: %s\n", @N@_idas_message(s)); return 3;
  }
  for (k = 0; k < nt; ++k) {
    if (fscanf(in, "%lf", &t) != 1) return 2;
    if ((rc = @N@_idas_step_to(s, t, x))) { fprintf(stderr, "step: %s\n", @N@_idas_message(s)); return 4; }
    printf("X");
    for (i = 0; i < @U@_NX; ++i) printf(" %.17g", x[i]);
    printf("\n");
  }
  rc = @N@_idas_step_to(s, t0, x);
  printf("B %d %s\n", rc, @N@_idas_message(s));
#if @U@_IDAS_HAS_JACOBIAN
  if (@N@_jac_dae(t0, x0, z0, NULL, p, J)) return 5;
#endif
  if (@N@_mass_dense(t0, x0, NULL, p, M)) return 5;
  printf("Z");
  for (i = 0; i < @U@_NZ; ++i) printf(" %.17g", z0[i]);
  printf("\nJ");
  for (i = 0; i < N * N; ++i) printf(" %.17g", J[i]);
  printf("\nM");
  for (i = 0; i < @U@_NW * @U@_NW; ++i) printf(" %.17g", M[i]);
  printf("\nS %ld\n", @N@_idas_num_steps(s));
  {
    @N@_idas_stats_t st;
    @N@_idas_stats(s, &st);
    printf("C %ld %ld %ld %ld %ld\n", st.steps, st.residuals, st.jacobians, st.setups, st.newton_iterations);
  }
  rc = @N@_idas_set_max_order(s, 0);
  printf("O %d %d\n", rc, @N@_idas_set_max_order(s, 6));
  rc = @N@_idas_set_max_order(s, 3);
  i = @N@_idas_set_max_order(s, 4);
  printf("P %d %d %s\n", rc, i, @N@_idas_message(s));
  @N@_idas_free(s);
  fclose(in);
  return 0;
}
"""


def _run(cmd, **kw):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if proc.returncode:
        pytest.fail(f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


def cmake_build(src: Path, out: Path, *args: str) -> Path:
    """Configure and build the CMake project in ``src`` into ``out`` (-O0: the tests time the build, not
    the code); returns ``out``."""
    _run([CMAKE, "-S", src, "-B", out, "-DCMAKE_C_FLAGS=-O0", *args])
    _run([CMAKE, "--build", out, "-j2"])
    return out


def _stiff_rod():
    import test_hard_cases as hc
    return parse_scene(hc.STIFF_AXIAL.format(n=3), ROOT / "examples")


SCENES = {
    "flexible_slider_crank": lambda: load_scene(ROOT / "examples" / "flexible_slider_crank.yaml"),
    "spin_up_beam": lambda: load_scene(ROOT / "examples" / "spin_up_beam.yaml"),
    "stiff_rod": _stiff_rod,
    # the first half second of the tumbling free beam (quaternion and mean-axis frame): over its 10 s the
    # two integrators' phase errors at rtol 1e-8 grow past 1e-6 of the range
    "free_beam": lambda: parse_scene((ROOT / "examples" / "free_beam.yaml").read_text().replace(
        "t_end: 10.0", "t_end: 0.5").replace("n_output: 1001", "n_output: 51"), ROOT / "examples"),
}
# the unknowns of the driver's Newton systems ("The Newton systems" in templates/idas.c.j2): z where
# every coordinate's rate is its velocity (joints, modes), all of (x, z) where rotation parameters move
# with N(q) w (the tumbling free beam)
REDUCED = {"flexible_slider_crank": "z", "spin_up_beam": "z", "stiff_rod": "z", "free_beam": "x+z"}


def _tagged(stdout: str, tag: str) -> np.ndarray:
    return np.array([[float(v) for v in line.split()[1:]] for line in stdout.splitlines() if line.startswith(tag + " ")
                     or line == tag])


def _fd_jacobian(model, t, x, z, p) -> np.ndarray:
    """d(ode, alg)/d(x, z) by central differences of the compiled residual (not the generated Jacobian)."""
    f = model.function("dae")
    e = np.zeros(0)

    def r(v):
        out = f(t, v[:len(x)], v[len(x):], p, e)
        return np.r_[np.array(out[0]).ravel(), np.array(out[1]).ravel()]
    v0 = np.r_[x, z]
    cols = []
    for i in range(len(v0)):
        h = 1e-6 * max(1.0, abs(v0[i]))
        d = np.zeros_like(v0)
        d[i] = h
        cols.append((r(v0 + d) - r(v0 - d)) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("key", [
    "flexible_slider_crank",
    pytest.param("spin_up_beam", marks=pytest.mark.slow),
    pytest.param("stiff_rod", marks=pytest.mark.slow),
    "free_beam",
])
def test_c_idas_driver_reproduces_symflex_run(key, tmp_path):
    """Same trajectory as ``symflex run`` (outputs to 1e-6 of their range, each of q and w to 1e-6 of its
    range); the slider-crank is built through SUNDIALS's find_library fallback and installed, and its
    program compiled with the strict flags from the pkg-config file alone."""
    scene = SCENES[key]()
    prep = prepare(scene)
    b = build(prep)
    model = load_model(b)
    name, lay = b.manifest.name, model.layout
    p = parameter_vector(prep, lay)
    x0 = consistent_x0(prep, model, p)
    ref = simulate_scene(prep, b, x0=x0)
    assert "jac_dae" in {row.key for row in b.manifest.functions}
    header = (b.directory / f"{name}_idas.h").read_text()
    assert f"#define {name.upper()}_IDAS_HAS_JACOBIAN 1" in header
    ns = int(re.search(r"#define NS_ (\d+)", (b.directory / f"{name}_idas.c").read_text()).group(1))
    assert ns == {"z": len(lay.z), "x+z": len(lay.x) + len(lay.z)}[REDUCED[key]]

    (tmp_path / "driver.c").write_text(DRIVER.replace("@N@", name).replace("@U@", name.upper()))
    fallback = key == "flexible_slider_crank"
    out = cmake_build(b.directory, tmp_path / "build", *(["-DCMAKE_DISABLE_FIND_PACKAGE_SUNDIALS=ON"] if fallback else []))
    if fallback:      # install, then build the program from the pkg-config file only
        prefix = tmp_path / "prefix"
        _run([CMAKE, "--install", out, "--prefix", prefix])
        pcdirs = sorted(str(d.parent) for d in prefix.rglob(f"{name}.pc"))
        assert pcdirs, f"{name}.pc not installed"
        env = dict(os.environ, PKG_CONFIG_PATH=os.pathsep.join(pcdirs))
        pkg = shutil.which("pkg-config") or shutil.which("pkgconf")
        if pkg is None:
            pytest.skip("pkg-config not installed")
        assert "-lsundials_idas" in _run([pkg, "--static", "--libs", name], env=env).stdout.split()
        flags = _run([pkg, "--cflags", "--libs", name], env=env).stdout.split()
        assert [Path(f[2:]).resolve() for f in flags if f.startswith("-I")] == [(prefix / "include" / name).resolve()]
        libdir = next(f[2:] for f in flags if f.startswith("-L"))
        _run([CC, *STRICT, "-O1", tmp_path / "driver.c", "-o", tmp_path / "driver", *flags, f"-Wl,-rpath,{libdir}"])
    else:
        _run([CC, *STRICT, "-O1", "-I", b.directory, tmp_path / "driver.c", "-o", tmp_path / "driver",
              out / f"lib{name}.a", "-lsundials_idas", "-lsundials_nvecserial", "-lsundials_sunmatrixdense",
              "-lsundials_sunlinsoldense", "-lm"])

    sim = scene.simulation
    lines = [f"{sim.rtol!r} {sim.atol!r}", " ".join(repr(float(v)) for v in p), " ".join(repr(float(v)) for v in x0),
             f"{float(ref.t[0])!r} {len(ref.t) - 1}", " ".join(repr(float(v)) for v in ref.t[1:])]
    (tmp_path / "in.txt").write_text("\n".join(lines) + "\n")
    res = _run([tmp_path / "driver", tmp_path / "in.txt"], env={})
    xc = np.vstack([x0, _tagged(res.stdout, "X")])
    assert xc.shape == ref.x.shape

    nq = lay.n_q
    for part in (slice(0, nq), slice(nq, None)):
        span = np.abs(ref.x[:, part]).max()
        assert np.abs(xc[:, part] - ref.x[:, part]).max() <= 1e-6 * span
    yc = evaluate_outputs(model, ref.t, xc, p)
    for k, nm in enumerate(lay.y):
        if nm == "constraint_drift":      # round-off in both: the loop stays closed
            assert np.abs(yc[:, k]).max() < 1e-9
            continue
        # 1e-6 of the range, or 10 atol for an output that stays near zero (a conserved component)
        assert np.abs(yc[:, k] - ref.y[:, k]).max() <= max(1e-6 * np.abs(ref.y[:, k]).max(), 10 * sim.atol), nm

    # IDAS's counters: the steps as num_steps counts them, at least one residual per step (the Newton
    # iterations), an analytic Jacobian (no residuals spent on differences), a factorization per Jacobian
    steps = int(_tagged(res.stdout, "S")[0][0])
    c_steps, c_res, c_jac, c_setups, c_newton = _tagged(res.stdout, "C")[0].astype(int)
    assert c_steps == steps and c_newton >= steps and c_res == c_newton and 0 < c_jac == c_setups <= c_newton
    # the order limit: 1 to 5, and after init only lowered (with a message)
    assert _tagged(res.stdout, "O")[0].tolist() == [-1, -1]
    order = [line for line in res.stdout.splitlines() if line.startswith("P ")][0].split(maxsplit=3)
    assert order[1:3] == ["0", "-1"] and "can only be lowered" in order[3]
    # stepping backwards is refused with a message
    back = [line for line in res.stdout.splitlines() if line.startswith("B ")][0]
    assert back.split()[1] == "-1" and "not before the current time" in back
    # z0, the Jacobian wrapper and the dense mass matrix against symflex's and CasADi's own values
    z0 = model.consistent_z(0.0, x0, p)
    np.testing.assert_allclose(_tagged(res.stdout, "Z")[0], z0, rtol=1e-12, atol=1e-12 * np.abs(z0).max())
    n = len(x0) + len(z0)
    J = _tagged(res.stdout, "J")[0].reshape(n, n, order="F")
    Jfd = _fd_jacobian(model, float(ref.t[0]), x0, z0, p)
    assert np.abs(J - Jfd).max() <= 1e-6 * np.abs(Jfd).max()
    assert np.count_nonzero(J) > n          # not only the identity-like blocks
    M = _tagged(res.stdout, "M")[0].reshape(lay.n_w, lay.n_w, order="F")
    Mref = np.array(model.function("mass")(0.0, x0, p, np.zeros(0)).full())
    np.testing.assert_allclose(M, Mref, rtol=0, atol=1e-14 * np.abs(Mref).max())


def test_a_library_without_an_analytic_jacobian_refuses_and_says_what_to_change(tmp_path):
    """``build.jacobian: finite_difference``: the driver compiles, and create fails with ENOJAC and the
    setting to change (the driver never differentiates by finite differences)."""
    text = (ROOT / "examples" / "two_mass.yaml").read_text() + "build: {jacobian: finite_difference}\n"
    b, _, _ = generate(prepare(parse_scene(text, ROOT / "examples")), tmp_path / "model")
    name = b.name
    assert "jac_dae" not in {row.key for row in b.manifest.functions}
    assert f"#define {name.upper()}_IDAS_HAS_JACOBIAN 0" in (b.directory / f"{name}_idas.h").read_text()
    (tmp_path / "driver.c").write_text(DRIVER.replace("@N@", name).replace("@U@", name.upper()))
    d = b.directory    # compiled directly (the CMake project is the same for every scene: tested above)
    _run([CC, *STRICT, "-O0", "-I", d, tmp_path / "driver.c", d / f"{name}.c", d / f"{name}_model.c",
          d / f"{name}_idas.c", "-o", tmp_path / "driver", "-lsundials_idas", "-lsundials_nvecserial",
          "-lsundials_sunmatrixdense", "-lsundials_sunlinsoldense", "-lm"])
    lay = b.manifest.layout
    (tmp_path / "in.txt").write_text("1e-8 1e-10\n" + " ".join(["0"] * len(lay.p)) + "\n"
                                     + " ".join(["0"] * len(lay.x)) + "\n0 1\n1\n")
    proc = subprocess.run([tmp_path / "driver", tmp_path / "in.txt"], capture_output=True, text=True)
    assert proc.returncode == 3
    assert proc.stdout.startswith("create -6 ") and "build: {jacobian: symbolic}" in proc.stdout


# ---- item: a closed loop in C (examples/embedding) ----

def _arm_build(tmp_path):
    from symflex.cli import main
    model_dir = tmp_path / "two_link_arm"
    assert main(["generate", str(ROOT / "examples" / "two_link_arm.yaml"), "--out", str(model_dir), "--values",
                 "-q"]) == 0
    out = cmake_build(ROOT / "examples" / "embedding", tmp_path / "build", f"-DMODEL_DIR={model_dir}")
    return model_dir, out


def _arm_run(exe, *args):
    proc = _run([exe, *args], env={})
    cols = proc.stdout.splitlines()[0].split(",")
    return dict(zip(cols, np.loadtxt(io.StringIO(proc.stdout), delimiter=",", skiprows=1).T))


def plot_arm(r: dict, path: Path, theta_f: float, t_move: float) -> None:
    """Tip path and time histories of the closed loop (matplotlib, Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplot_mosaic([["path", "theta"], ["path", "tip"], ["path", "tau"]], width_ratios=[1, 1.8])
    ax["path"].plot(r["tip_x"], r["tip_y"], lw=1)
    ax["path"].plot(r["tip_x"][-1], r["tip_y"][-1], "o", label="end")
    ax["path"].set(xlabel="tip x (m)", ylabel="tip y (m)", title="tip path", aspect="equal")
    ax["path"].legend()
    t = r["t"]
    s = np.clip(t / t_move, 0, 1)
    ax["theta"].plot(t, theta_f * s ** 3 * (10 - 15 * s + 6 * s ** 2), "k--", lw=1, label="reference")
    ax["theta"].plot(t, r["theta1"], label="theta1")
    ax["theta"].plot(t, r["theta2"], label="theta2 (passive)")
    ax["theta"].set(ylabel="rad")
    ax["theta"].legend(fontsize=8)
    fk = (0.5 * np.cos(r["theta1"]) + 0.5 * np.cos(r["theta1"] + r["theta2"]),
          0.5 * np.sin(r["theta1"]) + 0.5 * np.sin(r["theta1"] + r["theta2"]))
    ax["tip"].semilogy(t, np.hypot(r["tip_x"] - fk[0], r["tip_y"] - fk[1]) + 1e-12)
    ax["tip"].set(ylabel="m", title="tip off its rigid-arm position (the links' bending)")
    ax["tau"].step(t, r["tau1"], where="post")
    ax["tau"].set(xlabel="t (s)", ylabel="tau1 (N m)")
    fig.suptitle("two-link arm, PD on joint 1 in C (two_link_arm_idas)")
    fig.savefig(path, dpi=90)


@pytest.mark.slow
def test_closed_loop_example_settles_and_balances_its_energy(tmp_path):
    """examples/embedding/arm_pd.c (defaults: 0.5 rad in 2 s, kp 4, kd 3, 5 ms samples, 5 s). The
    scene has no damping and no gravity, so the energy output changes exactly by the work of the held
    torque, sum tau_k (theta1_k+1 - theta1_k); the arm comes to rest (the energy falls below 1e-3 of its
    peak), joint 1 to its reference and the tip within 2 % of its travel before 4 s. Joint 2 has no
    motor: it keeps a slow turn (its momentum changes only through terms of second order in the
    speeds), not checked. The plot (tip path, joint angles, the tip's offset from the rigid-arm
    position of its joint angles, the torque) goes to the test's directory."""
    model_dir, out = _arm_build(tmp_path)
    r = _arm_run(out / "arm_pd")
    plot_arm(r, tmp_path / "arm_pd.png", 0.5, 2.0)
    assert (tmp_path / "arm_pd.png").stat().st_size > 10000
    t, tau, th1, E = r["t"], r["tau1"], r["theta1"], r["energy"]
    assert len(t) == 1001 and np.abs(tau).max() < 10          # never saturated: a linear PD throughout
    work = np.r_[0.0, np.cumsum(tau[:-1] * np.diff(th1))]
    assert np.abs(E - E[0] - work).max() <= 1e-6 * E.max()
    assert E[-1] < 1e-3 * E.max()
    assert abs(th1[-1] - 0.5) < 5e-3
    # settled: the tip stays within 2 % of its travel from its final position (the usual 2 % settling time)
    dist = np.hypot(r["tip_x"] - r["tip_x"][-1], r["tip_y"] - r["tip_y"][-1])
    settle = t[np.nonzero(dist > 0.02 * dist[0])[0][-1] + 1]
    assert settle < 4.0, settle
    speed = np.hypot(np.gradient(r["tip_x"], t), np.gradient(r["tip_y"], t))
    assert speed[t > 4.0].max() < 0.05 * speed.max()

    # the same sampled loop through symflex's Python driver (CVODES on the ODE form), over the first second
    prep = prepare(load_scene(ROOT / "examples" / "two_link_arm.yaml"))
    model = load_model(build(prep))
    p = parameter_vector(prep, model.layout)
    iq, iu = model.layout.x.index("hub1.q"), model.layout.x.index("hub1.u")

    def pd(tk, x):
        s = min(tk / 2.0, 1.0)
        return [4.0 * (0.5 * s ** 3 * (10 - 15 * s + 6 * s ** 2) - x[iq]) - 3.0 * x[iu]]
    grid = t[:201]
    py = integrate(model, consistent_x0(prep, model, p), p, grid, Options("cvodes"), u=pd)
    for key in ("theta1", "theta2", "tip_x", "tip_y"):
        scale = np.abs(r[key][:201]).max()
        assert np.abs(py.output(key) - r[key][:201]).max() <= 1e-6 * max(scale, 0.1), key

    # bad inputs are refused, naming the input and its bounds
    probe = tmp_path / "bounds.c"
    probe.write_text('#include <stdio.h>\n#include "two_link_arm_idas.h"\n#include "two_link_arm_values.h"\n'
                     "int main(void) {\n  two_link_arm_idas *s; double u = 11.0; int rc;\n"
                     "  if (two_link_arm_idas_create(&s, 0.0, 1e-10, two_link_arm_p_scene) != TWO_LINK_ARM_IDAS_EARG) return 1;\n"
                     "  if (two_link_arm_idas_create(&s, 1e-8, 1e-10, two_link_arm_p_scene)) return 1;\n"
                     "  rc = two_link_arm_idas_init(s, 0.0, two_link_arm_x0_scene, &u);\n"
                     '  printf("%d %s\\n", rc, two_link_arm_idas_message(s));\n'
                     "  rc = two_link_arm_idas_step_to(s, 1.0, NULL);\n"
                     '  printf("%d %s\\n", rc, two_link_arm_idas_message(s));\n'
                     "  two_link_arm_idas_free(s);\n  return 0;\n}\n")
    lib = next(out.rglob("libtwo_link_arm.a"))
    _run([CC, *STRICT, "-I", model_dir, probe, "-o", tmp_path / "bounds", lib, "-lsundials_idas",
          "-lsundials_nvecserial", "-lsundials_sunmatrixdense", "-lsundials_sunlinsoldense", "-lm"])
    lines = _run([tmp_path / "bounds"], env={}).stdout.splitlines()
    assert lines[0].startswith("-1 input tau1 = 11 is outside its scene bounds [-10, 10] N m"), lines
    assert lines[1].startswith("-7 "), lines


def _with_integrator(path: Path, integrator: str, extra: str = ""):
    text = path.read_text()
    text = re.sub(r"integrator: \w+", f"integrator: {integrator}", text) if "integrator:" in text else \
        text.replace("simulation: {", f"simulation: {{integrator: {integrator}, ")
    return parse_scene(text + extra, path.parent)


@pytest.mark.slow      # the default run covers idas_c end to end through tests/test_fastrun.py (two-mass)
@pytest.mark.parametrize("scene_file", ["flexible_slider_crank.yaml", "two_link_arm.yaml"])
def test_symflex_runs_the_c_driver_as_integrator_idas_c(scene_file):
    """``simulation.integrator: idas_c`` (symflex.idas_c): symflex builds the generated driver beside the
    library and integrates through it in one call. At the scene's tolerances it is within 1e-6 of the
    range of q and of w of a converged solution (IDAS at rtol 1e-12), or no further from it than twice
    CasADi's IDAS at the same tolerances, with the inputs at their defaults and held per interval; it
    reports IDAS's counters."""
    path = ROOT / "examples" / scene_file
    scene = _with_integrator(path, "idas_c")
    assert scene.jacobian == "symbolic"           # auto resolves to what the driver needs
    prep = prepare(scene)
    b = build(prep)
    model = load_model(b)
    p = parameter_vector(prep, model.layout)
    x0 = consistent_x0(prep, model, p)
    sim = scene.simulation
    t = np.linspace(0.0, sim.t_end, sim.n_output)
    U = None
    if model.n_inputs:      # a held torque per interval, from the scene's own default at the interval's start
        U = np.array([model.u_or_default(tk, p) for tk in t[:-1]]) * 0.5
    runs = {m: integrate(model, x0, p, t, Options(m, sim.rtol, sim.atol), u=U) for m in ("idas_c", "idas")}
    c, ref = runs["idas_c"], runs["idas"]
    exact = integrate(model, x0, p, t, Options("idas", 1e-12, 1e-14), u=U)
    assert (b.directory / f"lib{b.manifest.name}_idas.so").exists()
    assert c.stats["method"] == "idas_c" and c.stats["nsteps"] > 0 and c.stats["njevals"] > 0
    assert c.stats["nfevals"] >= c.stats["nsteps"]
    nq = model.layout.n_q
    for part in (slice(0, nq), slice(nq, None)):      # q and w: to 1e-6 of the range, or as close to the
        span = np.abs(ref.x[:, part]).max()           # converged solution as CasADi's IDAS (within 2x)
        own = np.abs(ref.x[:, part] - exact.x[:, part]).max()
        assert np.abs(c.x[:, part] - exact.x[:, part]).max() <= max(2 * own, 1e-6 * span)


def test_idas_c_refuses_finite_difference_jacobians():
    from symflex.validate import SceneError
    with pytest.raises(SceneError, match=r"build\.jacobian.*idas_c needs the analytic Jacobian.*finite_difference"):
        _with_integrator(ROOT / "examples" / "two_mass.yaml", "idas_c", "build: {jacobian: finite_difference}\n")
