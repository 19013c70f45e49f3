"""The ``symflex`` command: subcommands mirror the pipeline's stages.

::

    symflex run [SCENE] [--out DIR]             derive, generate, build (or reuse), simulate
    symflex generate SCENE --out DIR             write the C project (--compile: build it; --values: p and x0 in C)
    symflex fmu SCENE [--out DIR]                export an FMI 2.0 Model Exchange and Co-Simulation FMU
    symflex sweep SCENE --set NAME=v1,v2 ...     run over a grid of parameters or body values on one build
    symflex equations SCENE [--frame F|all] [--out DIR]   LaTeX of the simplified equations
    symflex modes SCENE [--out DIR]              natural frequencies about a steady motion, Campbell sweep
    symflex animate SCENE [--out DIR]            a video (MP4, else GIF) of the bodies in motion, deformation magnified
    symflex linearize SCENE [--out DIR] [--time T [--from-run]]   A, B, C, D to .npz and .mat
    symflex bench SCENE --out DIR [--quick]      work-precision report, model axis, recommendation
    symflex prune SCENE [--tol 1e-3] [--out DIR] drop the terms that stay small along the motion, re-run, compare
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from .resources import default_scene


def _progress(quiet: bool):
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - t0:6.2f} s] {msg}", file=sys.stderr, flush=True)
    return say


def cmd_run(args) -> int:
    from .run import run_scene
    from .scene import load_scene
    scene = load_scene(args.scene or default_scene())
    out = Path(args.out) if args.out else Path("out") / scene.name
    say = _progress(args.quiet)
    say(f"scene {scene.name}: {len(scene.bodies)} bod{'y' if len(scene.bodies) == 1 else 'ies'}")
    r = run_scene(scene, out, cache=args.cache, progress=say, plot=not args.no_plot)
    if scene.effects.mode != "all":
        for name, rep in r.prepared.body_effects.items():
            print(f"effects of body {name} ({scene.effects.mode}, tolerance {scene.effects.tolerance:g}):")
            for line in rep.lines():
                print(f"  {line}")
    st = r.result.stats
    say(f"done: {st.get('nsteps', '?')} steps, integration {st['wall_time_s'] * 1e3:.1f} ms, "
        f"total {r.summary['timings_s']['total_s']:.2f} s")
    print(f"results: {r.files['csv']}")
    if "png" in r.files:
        print(f"plot:    {r.files['png']}")
    print(f"summary: {r.files['summary']}")
    for nm, v in r.summary["outputs"].items():
        print(f"  {nm:24s} final {v['final']: .9g}   range [{v['min']: .6g}, {v['max']: .6g}]")
    return 0


def cmd_generate(args) -> int:
    from .codegen import compile_bundle
    from .pipeline import equation_counts, generate, prepare
    from .scene import load_scene
    scene = load_scene(args.scene)
    say = _progress(args.quiet)
    prep = prepare(scene)
    bundle, eqs, timings = generate(prep, Path(args.out), say)
    if args.compile:
        say("compiling")
        compile_bundle(bundle, scene.opt_level)
    for f in bundle.sources:
        print(Path(args.out) / f)
    if args.values:
        from .codegen import write_values
        from .pipeline import parameter_vector
        from .run import initial_x
        lay = bundle.manifest.layout
        print(write_values(Path(args.out), bundle.name, prep.scene, parameter_vector(prep, lay),
                           initial_x(prep.scene, lay)))
    counts = equation_counts(prep, eqs)
    for body, c in counts["bodies"].items():
        print(f"operations of {body}: {json.dumps(c)}")
    print(f"operations: {json.dumps(counts['total'])}")
    return 0


def cmd_fmu(args) -> int:
    from .fmu import export_fmu
    from .scene import load_scene
    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else Path("out") / scene.name
    print(export_fmu(scene, out, Path(args.cache) if args.cache else None, _progress(args.quiet)))
    return 0


def cmd_sweep(args) -> int:
    from .scene import load_scene
    from .sweep import parse_settings, sweep_scene, sweep_table, write_sweep
    scene = load_scene(args.scene)
    grid = parse_settings(scene, args.set)
    r = sweep_scene(scene, grid, args.workers, args.scheduler, Path(args.cache) if args.cache else None,
                    _progress(args.quiet))
    out = Path(args.out) if args.out else Path("out") / scene.name / "sweep"
    files = write_sweep(r, out, f"{scene.name}: sweep over {', '.join(r.names)}")
    print(sweep_table(r), end="")
    for f in files.values():
        print(f)
    return 0


def cmd_equations(args) -> int:
    from .latex import counts_table, write_equations
    from .scene import load_scene
    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else Path("out") / scene.name
    say = _progress(args.quiet)
    files, counts = write_equations(scene, args.frame, out, pdf=not args.no_pdf, progress=say)
    print(counts_table(counts))
    for f in files:
        print(f)
    if not args.no_pdf and not any(f.suffix == ".pdf" for f in files):
        import shutil
        if shutil.which("pdflatex") is None:
            print("no LaTeX engine found (pdflatex is not on PATH): wrote the .tex only; for the PDF install "
                  "TeX Live (Debian: apt-get install texlive-latex-base texlive-latex-extra)")
        else:
            print("pdflatex failed on the document (see the warning above): wrote the .tex only")
    return 0


def cmd_modes(args) -> int:
    from .linearize import run_modes
    from .scene import load_scene
    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else Path("out") / scene.name
    r = run_modes(scene, out, cache=args.cache, progress=_progress(args.quiet))
    m = r["modes"]
    for k, (f, z) in enumerate(zip(m.frequencies_hz[:scene.analysis.n_frequencies], m.damping_ratios), start=1):
        print(f"  mode {k:3d}  {f: .9g} Hz  damping ratio {z: .3g}")
    for f in r["files"].values():
        print(f)
    return 0


def cmd_animate(args) -> int:
    from .animate import parse_size, run_animate
    from .scene import load_scene
    size = parse_size(args.size)
    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else Path("out") / scene.name
    r = run_animate(scene, out, magnify=args.magnify, frames=args.frames, fps=args.fps, size=size, fmt=args.format,
                    cache=args.cache, progress=_progress(args.quiet))
    ratio, body, d, L = r["deflection"]
    how = "default: " if r["default_magnify"] else ""
    if body is None:
        print(f"magnification {r['magnify']:g} ({how}no flexible body deflects)")
    else:
        print(f"magnification {r['magnify']:g} ({how}largest deflection {d:.3g} m on body {body} of size {L:.3g} m, "
              f"{ratio:.3g} of its size, shown as {ratio * r['magnify']:.3g})")
    print(f"{r['format']}: {r['frames']} frames, {r['size'][0]}x{r['size'][1]}")
    print(r["file"])
    return 0


def cmd_linearize(args) -> int:
    from .linear_model import run_linearize, summary_lines
    from .scene import load_scene
    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else Path("out") / scene.name / "linear"
    r = run_linearize(scene, out, time=args.time, from_run=args.from_run, cache=args.cache,
                      progress=_progress(args.quiet))
    for line in summary_lines(r["linear"], scene.analysis.n_frequencies):
        print(line)
    for f in r["files"].values():
        print(f)
    return 0


def cmd_bench(args) -> int:
    from .bench import bench_scene
    from .scene import load_scene
    scene = load_scene(args.scene)
    say = _progress(args.quiet)
    r = bench_scene(scene, Path(args.out), quick=args.quick, target_error=args.target_error, output=args.output,
                    progress=say)
    rec = r["recommendation"]
    if rec.get("method") is not None:
        what = f"rk_steps {rec['rtol_or_steps']}" if rec["method"] == "rk" else f"rtol {rec['rtol_or_steps']:g}"
        print(f"{'recommended' if rec['met'] else 'target not met; most accurate'}: {rec['method']} {what}, "
              f"{rec['time_s'] * 1e3:.3g} ms, error {rec['error']:.3g} (re-run {rec['rerun_error']:.3g}, "
              f"target {rec['target_error']:g})")
    for f in r["files"].values():
        print(f)
    return 0


def cmd_prune(args) -> int:
    from .prune import prune_scene, report_lines
    from .scene import load_scene
    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else Path("out") / scene.name
    r = prune_scene(scene, args.tol, out, cache=args.cache, progress=_progress(args.quiet))
    for line in report_lines(r):
        print(line)
    for f in r.get("files", {}).values():
        print(f)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="symflex", description=__doc__.split("\n")[0])
    ap.add_argument("-v", "--verbose", action="store_true", help="log the library's steps")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="derive, generate, build and simulate a scene")
    r.add_argument("scene", nargs="?", help="scene YAML (default: the bundled two-mass example)")
    r.add_argument("--out", help="output directory (default: out/<scene name>)")
    r.add_argument("--cache", help="build cache directory (default: $SYMFLEX_CACHE or ~/.cache/symflex)")
    r.add_argument("--no-plot", action="store_true", help="skip the PNG plot")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    r.set_defaults(func=cmd_run)
    g = sub.add_parser("generate", help="write the C project of a scene")
    g.add_argument("scene")
    g.add_argument("--out", required=True)
    g.add_argument("--compile", action="store_true", help="also build the shared library")
    g.add_argument("--values", action="store_true",
                   help="also write <name>_values.h: the scene's parameter vector and initial state as C arrays")
    g.add_argument("-q", "--quiet", action="store_true")
    g.set_defaults(func=cmd_generate)
    f = sub.add_parser("fmu", help="export the scene as an FMI 2.0 Model Exchange and Co-Simulation FMU")
    f.add_argument("scene")
    f.add_argument("--out", help="output directory (default: out/<scene name>)")
    f.add_argument("--cache", help="build cache directory (default: $SYMFLEX_CACHE or ~/.cache/symflex)")
    f.add_argument("-q", "--quiet", action="store_true")
    f.set_defaults(func=cmd_fmu)
    w = sub.add_parser("sweep", help="run a scene over a grid of its parameters or body values, on one build")
    w.add_argument("scene")
    w.add_argument("--set", action="append", default=[], metavar="NAME=VALUES",
                   help="a scene parameter (Os) or a body value (bodies[0].beam.E, or <body name>.E) and its "
                        "values: v1,v2,... or start:stop:count (count evenly spaced, ends included); repeat "
                        "for a grid. A body value that changes the structure (a mode count) is refused")
    w.add_argument("--out", help="output directory (default: out/<scene name>/sweep)")
    w.add_argument("--workers", type=int, default=None, help="worker processes (default: the CPU count)")
    w.add_argument("--scheduler", default="auto", choices=("auto", "dask", "processes", "serial"),
                   help="auto (a process pool), dask (a running dask.distributed client, else Dask's "
                        "process scheduler), processes or serial")
    w.add_argument("--cache", help="build cache directory (default: $SYMFLEX_CACHE or ~/.cache/symflex)")
    w.add_argument("-q", "--quiet", action="store_true")
    w.set_defaults(func=cmd_sweep)
    e = sub.add_parser("equations", help="write the simplified equations as LaTeX")
    e.add_argument("scene")
    e.add_argument("--frame", default=None, help="attached, centroidal, buckens, tisserand, free_modes or all "
                                                  "(default: the scene's)")
    e.add_argument("--out", help="output directory (default: out/<scene name>)")
    e.add_argument("--no-pdf", action="store_true", help="do not run pdflatex even if installed")
    e.add_argument("-q", "--quiet", action="store_true")
    e.set_defaults(func=cmd_equations)
    mo = sub.add_parser("modes", help="natural frequencies about a steady motion (and a Campbell sweep)")
    mo.add_argument("scene")
    mo.add_argument("--out", help="output directory (default: out/<scene name>)")
    mo.add_argument("--cache", help="build cache directory")
    mo.add_argument("-q", "--quiet", action="store_true")
    mo.set_defaults(func=cmd_modes)
    an = sub.add_parser("animate", help="a video of the bodies in motion (MP4 with ffmpeg, else GIF)",
                        description="Simulate the scene and draw its bodies from their material points, frame "
                                    "poses from the kinematics and deformation from the mode shapes magnified by "
                                    "--magnify, into DIR/animation.mp4 (an ffmpeg on PATH or imageio-ffmpeg) or "
                                    "DIR/animation.gif (Pillow). docs/animate.md.")
    an.add_argument("scene")
    an.add_argument("--out", help="output directory (default: out/<scene name>)")
    an.add_argument("--magnify", type=float, default=None, metavar="M",
                    help="deformation magnification (default: the largest deflection shows as 10%% of its "
                         "body's size, at least 1; printed)")
    an.add_argument("--frames", type=int, default=100, help="frames, evenly spaced rows of the output grid "
                                                             "(default 100, at most simulation.n_output)")
    an.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    an.add_argument("--size", default="640x480", metavar="WxH", help="pixels, even numbers (default 640x480)")
    an.add_argument("--format", default="auto", choices=("auto", "mp4", "gif"),
                    help="auto: mp4 if an ffmpeg is found, else gif")
    an.add_argument("--cache", help="build cache directory (default: $SYMFLEX_CACHE or ~/.cache/symflex)")
    an.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    an.set_defaults(func=cmd_animate)
    li = sub.add_parser("linearize", help="A, B, C, D about the steady motion (or a time of the run) to .npz and .mat",
                        description="Linearize the scene about an operating point: the steady motion of `analysis` "
                                    "(modal coordinates where the accelerations vanish, rates zero, inputs at their "
                                    "defaults) at --time (default analysis.time, else simulation.t_end), or with "
                                    "--from-run the state of the run at that time. Writes linear.npz and linear.mat "
                                    "(A, B, C, D, the operating point, state/input/output names and units, the "
                                    "method of each matrix) and prints sizes and the eigenvalues' frequencies.")
    li.add_argument("scene")
    li.add_argument("--out", help="output directory (default: out/<scene name>/linear)")
    li.add_argument("--time", type=float, default=None, metavar="T",
                    help="linearization time in s (default: analysis.time, else simulation.t_end)")
    li.add_argument("--from-run", action="store_true",
                    help="linearize about the run's state x(T) and inputs u(T) instead of the steady motion")
    li.add_argument("--cache", help="build cache directory (default: $SYMFLEX_CACHE or ~/.cache/symflex)")
    li.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    li.set_defaults(func=cmd_linearize)
    be = sub.add_parser("bench", help="work-precision of the integrators and cost of the model choices")
    be.add_argument("scene")
    be.add_argument("--out", required=True, help="output directory (report.md, CSV, PNG)")
    be.add_argument("--quick", action="store_true", help="fewer tolerances, repeats and model variants")
    be.add_argument("--target-error", type=float, default=1e-4,
                    help="relative error the recommendation must meet (default 1e-4)")
    be.add_argument("--output", help="output to measure (default: the scene's first output)")
    be.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    be.set_defaults(func=cmd_bench)
    pr = sub.add_parser("prune", help="drop the terms below a tolerance along the motion, rebuild, compare")
    pr.add_argument("scene")
    pr.add_argument("--tol", type=float, default=1e-3,
                    help="drop terms below this fraction of their row's largest term (default 1e-3)")
    pr.add_argument("--out", help="output directory (default: out/<scene name>): prune.json, equations_pruned.tex")
    pr.add_argument("--cache", help="build cache directory")
    pr.add_argument("-q", "--quiet", action="store_true")
    pr.set_defaults(func=cmd_prune)
    return ap


def main(argv=None) -> int:
    from .codegen import BuildError
    from .simulate import SimulationError
    from .validate import SceneError
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
    try:
        return args.func(args)
    except SceneError as e:
        print(f"symflex: invalid scene: {e}", file=sys.stderr)
        return 2
    except (BuildError, SimulationError) as e:
        print(f"symflex: {e}", file=sys.stderr)
        return 3
    except (OSError, ValueError) as e:
        print(f"symflex: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
