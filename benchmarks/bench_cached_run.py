"""Wall time of a whole `symflex run` (process start to exit): cold build vs reused build.

    python benchmarks/bench_cached_run.py [SCENE ...] [--repeats 5]

For each scene: one run with an empty build cache (derive, generate, compile,
simulate), then repeated runs of the unchanged scene, which reuse the build.
Prints the medians and their ratio. Target: a repeated run <= 2 s in all.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def timed_run(scene, out, env):
    tic = time.perf_counter()
    subprocess.run([sys.executable, "-m", "symflex.cli", "run", str(scene), "--out", str(out), "-q"],
                   check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - tic


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="*", default=[ROOT / "examples" / "two_mass.yaml",
                                                   ROOT / "examples" / "spin_up_beam.yaml"])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{'scene':28s} {'cold [s]':>9s} {'repeated [s]':>13s} {'ratio':>7s}")
    for scene in args.scenes:
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, SYMFLEX_CACHE=str(Path(tmp) / "cache"))
            cold = timed_run(scene, Path(tmp) / "out", env)
            warm = statistics.median(timed_run(scene, Path(tmp) / "out", env) for _ in range(args.repeats))
        print(f"{Path(scene).stem:28s} {cold:9.2f} {warm:13.2f} {cold / warm:7.1f}x")


if __name__ == "__main__":
    main()
