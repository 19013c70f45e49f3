"""Export a scene as an FMI 2.0 Co-Simulation FMU (``symflex fmu``).

The FMU wraps the scene's generated C (no Python or CasADi inside): ``fmi2DoStep`` advances
the state by the model's compiled RK4 step in equal substeps of at most ``rk_max_step`` (by
default the scene's output interval over its ``rk_steps``), the outputs are the scene's. Its
variables, by value reference:

* the scene's outputs (causality output);
* the state ``x.<name>`` (local, its start the scene's consistent initial state, settable before
  initialization);
* every entry of the parameter vector ``p.<name>`` (parameters, fixed: invariants, material
  points, ``param.<name>`` scene parameters, gravity), so one FMU serves other values too;
* ``rk_max_step`` (parameter, s).

The archive holds ``modelDescription.xml``, ``binaries/<platform>/<name>.so`` (built with the
strict flags) and ``sources/`` (the C files); entries are sorted and time-stamped 1980-01-01,
and the file is written to a temporary name and renamed.
"""

from __future__ import annotations

import hashlib
import io
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from . import __version__
from .codegen import CFLAGS, BuildError, _env, write_atomic
from .scene import Scene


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


def model_description(name: str, scene: Scene, layout, p, x0, h_max: float, guid: str) -> str:
    """The modelDescription.xml text (variables by value reference: outputs, states, parameters, rk_max_step)."""
    variables = []
    for i, nm in enumerate(layout.y):
        variables.append(dict(name=nm, vr=i, causality="output", variability="continuous", initial=None, start=None,
                              description="scene output"))
    ny, nx = len(layout.y), len(layout.x)
    for i, nm in enumerate(layout.x):
        variables.append(dict(name=f"x.{nm}", vr=ny + i, causality="local", variability="continuous",
                              initial="exact", start=_num(x0[i]), description="state (initial value)"))
    for i, nm in enumerate(layout.p):
        variables.append(dict(name=f"p.{nm}", vr=ny + nx + i, causality="parameter", variability="fixed",
                              initial="exact", start=_num(p[i]), description=None))
    variables.append(dict(name="rk_max_step", vr=ny + nx + len(layout.p), causality="parameter",
                          variability="fixed", initial="exact", start=_num(h_max),
                          description="largest RK4 substep of fmi2DoStep [s]"))
    sim = scene.simulation
    text = _env().get_template("modelDescription.xml.j2").render(
        name=name, guid=guid, scene=scene.name, version=__version__, t0="0", t_end=_num(sim.t_end),
        step=_num(sim.t_end / max(sim.n_output - 1, 1)), variables=variables,
        outputs=list(range(1, ny + 1)))
    return text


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
    if lay.u:
        raise BuildError(f"symflex fmu: the scene has inputs ({', '.join(lay.u)}); FMU input variables are not "
                         "exported yet: remove `inputs` (write their defaults into the expressions) to export")
    name = b.manifest.name
    p = parameter_vector(prep, lay)
    x0 = consistent_x0(prep, model, p)
    sim = scene.simulation
    h_max = sim.t_end / max(sim.n_output - 1, 1) / sim.rk_steps
    guid = "{" + hashlib.sha256("|".join([b.manifest.digest, *map(_num, p), *map(_num, x0), _num(h_max)])
                                .encode()).hexdigest()[:32] + "}"
    xml = model_description(name, scene, lay, p, x0, h_max, guid)
    csrc = _env().get_template("fmu.c.j2").render(
        name=name, NAME=name.upper(), guid=guid, h_max=_num(h_max),
        x0=", ".join(map(_num, x0)), p=", ".join(map(_num, p)))
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise BuildError("no C compiler found (install gcc, or set CC)")
    plat = _platform()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sources = [f for f in b.manifest.files if f.endswith((".c", ".h"))]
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
    say(f"wrote {path}")
    return path


def fmu_variables(path: Path) -> list[str]:
    """The variable names of an FMU written by :func:`export_fmu` (in value-reference order)."""
    import xml.etree.ElementTree as ET
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return [v.get("name") for v in root.iter("ScalarVariable")]


__all__ = ["export_fmu", "fmu_variables", "model_description"]
