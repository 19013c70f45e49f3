"""C code generation, rendering and compilation.

``generate`` writes a self-contained C project into a directory: CasADi's C
for every model function (with the Jacobians IDAS and CVODES ask for), a
header and a thin wrapper rendered from ``templates/``, a Makefile and a
``manifest.json`` that records the layout and the content hash. ``compile``
builds the shared library with the strict flags the C must pass. Every file
is written to a temporary name and renamed, so nothing is left half-written.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import subprocess
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from .embed import IDAS_TEMPLATES, embedding_context
from .manifest import Manifest
from .model import CasadiModel
from .resources import templates_dir

log = logging.getLogger(__name__)

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"]
# generated file -> template (None: written by CasADi); the IDAS driver (embed.IDAS_TEMPLATES) only for a
# model with states
TEMPLATES = {"{name}_model.h": "model.h.j2", "{name}_model.c": "model.c.j2", "Makefile": "Makefile.j2",
             "{name}_idas.h": "idas.h.j2", "{name}_idas.c": "idas.c.j2", "CMakeLists.txt": "CMakeLists.txt.j2",
             "{name}.pc": "pc.j2"}


class BuildError(RuntimeError):
    """The C compiler failed; the message carries its output."""


@dataclass(frozen=True)
class CodeBundle:
    directory: Path
    name: str
    sources: tuple
    manifest: Manifest

    @property
    def library(self) -> Path:
        return self.directory / f"lib{self.name}.so"


def _umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a plain new file gets under the current umask (0o644 under 022): what ``open`` would
    give; ``mkstemp`` alone gives 0o600."""
    return 0o666 & ~_umask()


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory, renamed into place
    (readers see the old or the new file, never a part); the file gets the umask's mode.

    Parameters
    ----------
    path : Path
        The target (its directory is created if needed).
    data : str or bytes
        The content (str is written as UTF-8).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)


@contextmanager
def atomic_output(path: Path, suffix: str = ".tmp", mode: int | None = None):
    """A private temporary name next to ``path`` for a writer that needs a file name (a plot, a
    compiler); renamed onto ``path`` with the umask's mode when the block ends, removed on error.

    Parameters
    ----------
    path : Path
        The target.
    suffix : str
        The temporary name's suffix (some writers pick the format from it, e.g. ``.png``).
    mode : int, optional
        File mode (default :func:`file_mode`).

    Yields
    ------
    str
        The temporary file's path (it exists, empty).
    """
    path = Path(path)
    # the writer's pid in the name: a later run removes what a killed writer left (cache.clean_stale_temporaries)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, file_mode() if mode is None else mode)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# GCC 12's -Wdangling-pointer flags CasADi's call frames when a called function's output is a scalar: the
# address of the caller's local is stored in the res array passed to the callee and used only during the
# call (a false positive; seen on a one-degree-of-freedom system). Only that warning, only on GCC >= 12.
DANGLING_POINTER_NOTE = ("#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 12\n"
                         "#pragma GCC diagnostic ignored \"-Wdangling-pointer\"\n#endif\n")

_DEF = re.compile(r"^((?:static |CASADI_SYMBOL_EXPORT )[^;(=]*\b\w+)\(([^)]*)\) \{$")


def mark_unused_parameters(src: str) -> str:
    """Add ``(void)arg;`` to each function CasADi emits (it leaves some unused; -Wextra rejects that)."""
    out = []
    for line in src.splitlines():
        m = _DEF.match(line)
        if m and m.group(2).strip() not in ("", "void"):
            names = [re.findall(r"(\w+)\s*$", a.strip())[0] for a in m.group(2).split(",")]
            line = line + " " + " ".join(f"(void){nm};" for nm in names)
        out.append(line)
    return "\n".join(out) + "\n"


def _env() -> jinja2.Environment:
    import jinja2     # (here: a run that reuses a build renders no template)
    return jinja2.Environment(loader=jinja2.FunctionLoader(_template_source), undefined=jinja2.StrictUndefined,
                              keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True)


def _template_source(name: str):
    return (templates_dir() / name).read_text(encoding="utf-8")


def template_digest() -> str:
    import hashlib
    h = hashlib.sha256()
    for tpl in sorted(set(TEMPLATES.values()) | {"equations.tex.j2"}):
        h.update(tpl.encode())
        h.update(_template_source(tpl).encode())
    return h.hexdigest()


def function_table(model: CasadiModel) -> list[dict]:
    """One row per exported function: C name, inputs and outputs with sizes."""
    rows = []
    for key in sorted(model.functions):
        f = model.functions[key]
        wrap = not key.startswith("jac_") and any(f.numel_out(i) for i in range(f.n_out()))
        rows.append({"key": key, "c_name": f.name(), "wrap": wrap,
                     "inputs": [{"name": f.name_in(i), "size": int(f.numel_in(i))} for i in range(f.n_in())],
                     "outputs": [{"name": f.name_out(i), "size": int(f.numel_out(i))} for i in range(f.n_out())],
                     "sz_arg": max(1, int(f.sz_arg())), "sz_res": max(1, int(f.sz_res())),
                     "sz_iw": max(1, int(f.sz_iw())), "sz_w": max(1, int(f.sz_w())),
                     "instructions": int(f.n_instructions())})
    return rows


def resolve_opt(opt: str, c_bytes: int) -> str:
    """``auto``: -O2 for up to 1 MB of C, -O1 up to 3 MB, -O0 beyond (gcc's optimiser is superlinear in
    function size: 4 MB of generated C took 135 s at -O2, 16 s at -O1, 7.5 s at -O0 here)."""
    if opt != "auto":
        return opt
    return "-O2" if c_bytes <= 1_000_000 else "-O1" if c_bytes <= 3_000_000 else "-O0"


def generate(model: CasadiModel, directory: str | Path, manifest: dict) -> CodeBundle:
    """Write the C project of ``model`` into ``directory`` (created if needed); ``manifest`` holds the
    keys the pipeline knows (digest, versions, structure, counts, ...), codegen adds the rest."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    name = model.name
    cname = f"{name}.c"
    with tempfile.TemporaryDirectory(dir=directory, prefix=f".gen.{os.getpid()}.") as tmp:
        cg = ca.CodeGenerator(cname, {"with_header": True})
        for key in sorted(model.functions):
            cg.add(model.functions[key])
        cg.generate(tmp + os.sep)
        c_src = DANGLING_POINTER_NOTE + mark_unused_parameters(Path(tmp, cname).read_text())
        h_src = Path(tmp, f"{name}.h").read_text()
    write_atomic(directory / cname, c_src)
    write_atomic(directory / f"{name}.h", h_src)
    table = function_table(model)
    ctx = {"name": name, "NAME": name.upper(), "layout": model.layout.to_dict(), "functions": table,
           "cflags": " ".join(CFLAGS), "opt": resolve_opt(manifest.get("opt_level", "auto"), len(c_src)),
           "sources": [cname, f"{name}_model.c"], "embed": embedding_context(model)}
    env = _env()
    files = [cname, f"{name}.h"]
    for out, tpl in TEMPLATES.items():
        if tpl in IDAS_TEMPLATES and not ctx["embed"]["idas"]:
            continue
        fn = out.format(name=name)
        write_atomic(directory / fn, env.get_template(tpl).render(**ctx))
        files.append(fn)
    full_manifest = Manifest.from_dict(dict(manifest, name=name, layout=model.layout.to_dict(), functions=table,
                                            files=sorted(files), c_bytes=len(c_src), opt_level_used=ctx["opt"]))
    write_atomic(directory / "manifest.json", full_manifest.to_json())
    return CodeBundle(directory, name, tuple(sorted(files)), full_manifest)


def compile_bundle(bundle: CodeBundle, opt: str = "auto", cc: str | None = None) -> Path:
    """Compile the bundle into ``lib<name>.so`` with the strict flags; returns its path."""
    opt = resolve_opt(opt, bundle.manifest.c_bytes) if opt == "auto" else opt
    size = (bundle.directory / f"{bundle.name}.c").stat().st_size
    limit = float(os.environ.get("SYMFLEX_MAX_C_MB", "200")) * 1e6
    if size > limit:
        raise BuildError(f"the generated C is {size / 1e6:.0f} MB, over the {limit / 1e6:.0f} MB limit "
                         "(SYMFLEX_MAX_C_MB): the model is too large for a flat symbolic assembly; fewer bodies "
                         "or modes, or raise the limit")
    cc = cc or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise BuildError("no C compiler found (install gcc, or set CC)")
    d = bundle.directory
    srcs = [str(d / f"{bundle.name}.c"), str(d / f"{bundle.name}_model.c")]
    from .cache import clean_stale_temporaries
    clean_stale_temporaries(d)
    with atomic_output(bundle.library, suffix=".so", mode=0o777 & ~_umask()) as tmp:
        cmd = [cc, *CFLAGS, opt, "-fPIC", "-shared", "-I", str(d), *srcs, "-o", tmp, "-lm"]
        log.info("compiling %s", " ".join(cmd))
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"C compilation failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
    return bundle.library


def write_values(directory: Path, name: str, scene, p, x0) -> Path:
    """``<name>_values.h``: the scene's parameter vector and initial state as C arrays (``%.17g``), for
    programs that embed the generated code without Python."""
    def fmt(v):
        return "%.17g" % float(v)
    text = _env().get_template("values.h.j2").render(
        name=name, NAME=name.upper(), scene=scene.name, loops=bool(getattr(scene, "loops", ())),
        p=[fmt(v) for v in p], x0=[fmt(v) for v in x0])
    path = Path(directory) / f"{name}_values.h"
    write_atomic(path, text)
    return path

