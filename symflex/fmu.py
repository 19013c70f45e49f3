"""Export a scene as an FMI 2.0 FMU for Model Exchange and Co-Simulation (``symflex fmu``).

One ``modelDescription.xml`` declares both interfaces; one binary (one ``modelIdentifier``) holds
them, built from the scene's generated C (no Python or CasADi inside), with the strict flags.

* Model Exchange: the continuous states are the model's x, their derivatives the explicit form
  ``<name>_eval_ode`` (the constraints of closed loops and Tisserand frames are solved inside it
  with their Baumgarte stabilisation, so the importer's integrator sees an ODE; docs/fmu.md).
* Co-Simulation: ``fmi2DoStep`` advances x by the compiled RK4 step in equal substeps of at most
  ``rk_max_step`` (by default the scene's output interval over its ``rk_steps``), the inputs held
  over the step.

Variables, by value reference (the ScalarVariable index is the value reference + 1):

* the scene's outputs (causality output; units by output kind, :mod:`symflex.units`);
* the states ``x.<name>`` (local, start: the consistent initial state) and their derivatives
  ``der(x.<name>)`` (units from the joint type, body source and frame, :func:`symflex.units.state_units`);
* the scene's inputs (causality input, unit, min and max from the scene; start: the default, or an
  expression default's value at t = 0: inside the FMU the input replaces its default);
* every entry of the parameter vector ``p.<name>`` (parameters, fixed), and ``rk_max_step``.

``providesDirectionalDerivative``: the derivatives' directional derivatives (knowns: states and
inputs) come from the generated ``jac_<name>_ode`` (blocks ode/x, ode/u), the outputs' from
``jac_<name>_outputs`` or, for outputs through the solve (reactions), by a central difference
along the direction. A model without ``jac_ode`` (a composed model) exports with the flag false.
FMU states can be got, set and serialized (a copy of t, x, u, p, rk_max_step).

The archive holds ``modelDescription.xml``, ``binaries/<platform>/<name>.so`` and ``sources/``;
entries are sorted and time-stamped 1980-01-01; the file is written to a temporary name and renamed.
"""

from __future__ import annotations

import hashlib
import io
import logging
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from . import __version__, expr as ex, units
from .codegen import CFLAGS, BuildError, _env, write_atomic
from .scene import Scene
from .units import DIMENSIONLESS

log = logging.getLogger(__name__)

#: FMI unit name -> exponents of its SI base units (FMI 2.0 ``BaseUnit``; rad counts as a base unit).
BASE_UNITS = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
    "s": {"s": 1}, "kg": {"kg": 1}, "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3},
    "kg.m/s": {"kg": 1, "m": 1, "s": -1}, "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
}
_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_DIMENSIONLESS = (None, DIMENSIONLESS)
OUTPUT_UNITS = units.OUTPUT_UNITS    # the unit of each output kind: symflex.units


def _platform() -> str:
    bits = "64" if sys.maxsize > 2**32 else "32"
    if sys.platform.startswith("linux"):
        return "linux" + bits
    if sys.platform == "darwin":
        return "darwin" + bits
    raise BuildError(f"symflex fmu: platform {sys.platform} / {platform.machine()} is not supported "
                     "(FMU binaries are built with the C compiler of a Linux or macOS machine)")


def _num(v) -> str:
    return "%.17g" % float(v)


def fmi_unit(text: str) -> str | None:
    """A scene unit as an FMI unit name: ``"N m"``, ``"N*m"`` -> ``"N.m"``, ``"kg m^2/s"`` ->
    ``"kg.m2/s"``; other text is kept as it is (declared without base units); ``""`` -> None."""
    text = (text or "").strip()
    if not text:
        return None
    norm = ".".join(text.replace("*", " ").split()).replace("^", "").replace("./", "/").replace("/.", "/")
    return norm if norm in BASE_UNITS else text


def state_units(scene: Scene, layout) -> list:
    """The unit of each state as an FMI unit name (None: dimensionless, e.g. quaternions, or mixed);
    from :func:`symflex.units.state_units`."""
    return [None if u in _DIMENSIONLESS else fmi_unit(u) for u in units.state_units(scene, layout)]


def output_units(scene: Scene) -> list:
    """The unit of each output as an FMI unit name (None: dimensionless or mixed); from
    :func:`symflex.units.output_units`."""
    return [None if u in _DIMENSIONLESS else fmi_unit(u) for u in units.output_units(scene)]


def _unit_definitions(names) -> list:
    defs = []
    for nm in sorted({n for n in names if n}):
        base = BASE_UNITS.get(nm, {})
        defs.append({"name": nm, "base": [(k, base[k]) for k in _BASE_ORDER if k in base]})
    return defs


def jacobian_info(b, key: str, n_rows: int) -> dict | None:
    """What the FMU's C needs of ``jac_<name>_<key>`` (None if the library has none): C name, work
    sizes, argument and block indices, nonzeros, and each row's structural dependencies on x and u."""
    row = next((r for r in b.manifest.functions if r.key == f"jac_{key}"), None)
    if row is None:
        return None
    import casadi as ca
    f = ca.external(row.c_name, str(b.library))
    ins = [i.name for i in row.inputs]
    outs = [o.name for o in row.outputs]
    tag = "ode" if key == "ode" else "y"
    o_x = outs.index(f"jac_{tag}_x")
    o_u = outs.index(f"jac_{tag}_u") if f.numel_in(ins.index("u")) else None
    deps = [{"x": set(), "u": set()} for _ in range(n_rows)]
    nnz = {}
    for blk, o in (("x", o_x), ("u", o_u)):
        if o is None:
            continue
        sp = f.sparsity_out(o)
        nnz[blk] = sp.nnz()
        for r, c in zip(*sp.get_triplet()):
            deps[r][blk].add(c)
    return dict(tag="outputs" if key == "outputs" else "ode", what="outputs" if key == "outputs" else "xdot",
                c_name=row.c_name, sz_arg=row.sz_arg, sz_res=row.sz_res, sz_iw=row.sz_iw, sz_w=row.sz_w,
                i_t=ins.index("t"), i_x=ins.index("x"), i_p=ins.index("p"), i_u=ins.index("u"), o_x=o_x, o_u=o_u,
                nnz_x=max(nnz.get("x", 1), 1), nnz_u=max(nnz.get("u", 1), 1), rows=n_rows, deps=deps)


def _inputs(scene: Scene, layout, u0) -> list:
    """The input variables' fields (start, bounds, description) in the order of u."""
    inputs = {i.name: i for i in scene.inputs}
    out = []
    for k, e in enumerate(layout.u_entries):
        inp = inputs[e["name"]]
        desc = e.get("description") or "control input"
        if not isinstance(inp.default, ex.Num):
            desc += (f"; the scene's default {inp.default_text} (an expression of t) is replaced by this input "
                     "in the FMU; start: its value at t = 0")
        out.append(dict(name=e["name"], unit=fmi_unit(e.get("unit", "")), start=float(u0[k]), description=desc,
                        min=e.get("min"), max=e.get("max")))
    return out


def model_description(name: str, scene: Scene, layout, p, x0, h_max: float, guid: str, u0=(), jac_ode=None,
                      jac_y=None, directional: bool = False) -> str:
    """The modelDescription.xml text (variables by value reference: outputs, states, derivatives, inputs,
    parameters, rk_max_step; ``jac_ode``/``jac_y`` (:func:`jacobian_info`) give the dependencies)."""
    ny, nx, nu = len(layout.y), len(layout.x), len(layout.u)
    vr_x, vr_dx, vr_u = ny, ny + nx, ny + 2 * nx
    yu, xu = output_units(scene), state_units(scene, layout)
    u_x = units.state_units(scene, layout)
    ins = _inputs(scene, layout, u0)
    var = []

    def add(name, causality, variability, initial=None, start=None, description=None, unit=None, **kw):
        var.append(dict(name=name, vr=len(var), causality=causality, variability=variability, initial=initial,
                        start=None if start is None else _num(start), description=description, unit=unit,
                        derivative=kw.get("derivative"), min=kw.get("min"), max=kw.get("max")))
    for i, nm in enumerate(layout.y):
        add(nm, "output", "continuous", description="scene output", unit=yu[i])
    for i, nm in enumerate(layout.x):
        add(f"x.{nm}", "local", "continuous", "exact", x0[i], "state (initial value)", xu[i])
    for i, nm in enumerate(layout.x):
        add(f"der(x.{nm})", "local", "continuous", unit=fmi_unit(units.rate_unit(u_x[i])),
            derivative=vr_x + i + 1)
    for e in ins:
        bound = {k: _num(e[k]) if e[k] is not None and math.isfinite(e[k]) else None for k in ("min", "max")}
        add(e["name"], "input", "continuous", None, e["start"], e["description"], e["unit"], **bound)
    for i, nm in enumerate(layout.p):
        add(f"p.{nm}", "parameter", "fixed", "exact", p[i])
    add("rk_max_step", "parameter", "fixed", "exact", h_max, "largest RK4 substep of fmi2DoStep [s]", "s")
    seen = {}
    for v in var:
        if v["name"] in seen:
            raise BuildError(f"symflex fmu: two FMU variables are named {v['name']!r} (an output, an input or "
                             "rk_max_step); rename the scene's output or input")
        seen[v["name"]] = v

    def deps(info, r):
        if info is None:
            return None
        d = info["deps"][r]
        return sorted([vr_x + c + 1 for c in d["x"]] + [vr_u + c + 1 for c in d["u"]])
    outputs = [dict(index=i + 1, deps=deps(jac_y, i)) for i in range(ny)]
    derivatives = [dict(index=vr_dx + i + 1, deps=deps(jac_ode, i)) for i in range(nx)]
    sim = scene.simulation
    return _env().get_template("modelDescription.xml.j2").render(
        name=name, guid=guid, scene=scene.name, version=__version__, t0="0", t_end=_num(sim.t_end),
        step=_num(sim.t_end / max(sim.n_output - 1, 1)), variables=var,
        units=_unit_definitions(v["unit"] for v in var), directional="true" if directional else "false",
        outputs=outputs, derivatives=derivatives,
        initial=[i + 1 for i in range(ny)] + [vr_dx + i + 1 for i in range(nx)])


def _c_list(values) -> str:
    return ", ".join("HUGE_VAL" if v == math.inf else "-HUGE_VAL" if v == -math.inf else _num(v) for v in values)


def export_fmu(scene: Scene, out: Path, cache: Path | None = None, progress=None) -> Path:
    """Build the scene (or reuse its build) and write ``out/<name>.fmu``; returns its path."""
    from .pipeline import build, parameter_vector, prepare
    from .run import consistent_x0, load_model
    say = progress or (lambda msg: None)
    prep = prepare(scene)
    b = build(prep, cache, progress)
    model = load_model(b)
    lay = model.layout
    if not lay.x:
        raise BuildError("symflex fmu: the scene has no states (everything is prescribed); nothing to integrate")
    if scene.loops and not any(o.kind == "constraint_drift" for o in scene.outputs):
        log.warning("symflex fmu: the scene has loops but no constraint_drift output; add one to watch the "
                    "loop closure in the FMU")
    name = b.manifest.name
    p = parameter_vector(prep, lay)
    x0 = consistent_x0(prep, model, p)
    u0 = model.u_or_default(0.0, p)
    sim = scene.simulation
    h_max = sim.t_end / max(sim.n_output - 1, 1) / sim.rk_steps
    jac_ode = jacobian_info(b, "ode", len(lay.x))
    jac_y = jacobian_info(b, "outputs", len(lay.y)) if lay.y else None
    directional = jac_ode is not None
    fd_outputs = directional and bool(lay.y) and jac_y is None
    if not directional:
        log.info("symflex fmu: %s has no generated jac_ode (a composed model): providesDirectionalDerivative "
                 "is false", name)
    guid = "{" + hashlib.sha256("|".join([b.manifest.digest, *map(_num, p), *map(_num, x0), *map(_num, u0),
                                          _num(h_max)]).encode()).hexdigest()[:32] + "}"
    xml = model_description(name, scene, lay, p, x0, h_max, guid, u0, jac_ode, jac_y, directional)
    bounds = [(e.get("min"), e.get("max")) for e in lay.u_entries]
    csrc = _env().get_template("fmu.c.j2").render(
        name=name, NAME=name.upper(), guid=guid, magic="0x" + guid[1:9], h_max=_num(h_max), nu=len(lay.u),
        x0=", ".join(map(_num, x0)), p=", ".join(map(_num, p)), u0=_c_list(u0),
        u_min=_c_list(-math.inf if lo is None else lo for lo, _ in bounds),
        u_max=_c_list(math.inf if hi is None else hi for _, hi in bounds),
        u_names=", ".join(f'"{n}"' for n in lay.u), directional="true" if directional else "false",
        jacs=[j for j in (jac_ode, jac_y) if j is not None and directional], fd_outputs=fd_outputs,
        dd_note="none (no generated Jacobian)" if not directional else
        "d(xdot) from jac_ode, d(y) " + ("by central differences" if fd_outputs else "from jac_outputs"))
    path = _package(b, name, xml, csrc, Path(out), say)
    say(f"wrote {path}")
    return path


def _package(b, name: str, xml: str, csrc: str, out: Path, say) -> Path:
    """Compile the FMU binary with the strict flags and write the archive atomically."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise BuildError("no C compiler found (install gcc, or set CC)")
    plat = _platform()
    out.mkdir(parents=True, exist_ok=True)
    sources = [f for f in b.manifest.files if f.endswith((".c", ".h")) and "_idas." not in f]   # (the IDAS driver needs SUNDIALS)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for f in sources:
            shutil.copyfile(b.directory / f, tmp / f)
        (tmp / f"{name}_fmu.c").write_text(csrc)
        lib = tmp / f"{name}.so"
        say(f"compiling the FMU binary ({plat})")
        cmd = [cc, *CFLAGS, b.manifest.opt_level_used or "-O2", "-fPIC", "-shared", "-I", str(tmp),
               str(tmp / f"{name}_fmu.c"), str(tmp / f"{name}.c"), str(tmp / f"{name}_model.c"), "-o", str(lib), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"FMU compilation failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
        entries = {"modelDescription.xml": xml.encode(), f"binaries/{plat}/{name}.so": lib.read_bytes()}
        for f in sorted(sources + [f"{name}_fmu.c"]):
            entries[f"sources/{f}"] = (tmp / f).read_bytes()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for arc in sorted(entries):
            info = zipfile.ZipInfo(arc, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if arc.endswith(".so") else 0o644) << 16
            z.writestr(info, entries[arc])
    path = out / f"{name}.fmu"
    write_atomic(path, buf.getvalue())
    return path


def fmu_variables(path: Path) -> list[str]:
    """The variable names of an FMU written by :func:`export_fmu` (in value-reference order)."""
    import xml.etree.ElementTree as ET
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return [v.get("name") for v in root.iter("ScalarVariable")]


__all__ = ["export_fmu", "fmu_variables", "model_description", "fmi_unit", "state_units", "output_units",
           "BASE_UNITS", "OUTPUT_UNITS"]
