"""The whole workflow on a phantom campaign: wall time, per-rule times and peak memory from the benchmark files,
and what 1,000 actors would cost on a cluster.

    python bench/workflow.py [--actors 10] [--expressions smile sad surprise anger disgust] [--takes 5]
                             [--size 640x512] [--nodes 3000] [--modes 50] [--cores 2] [--keep DIR]

Runs `snakemake --cores N` in a scratch copy of the workflow (the phantom rule makes the session), then reads
benchmarks/**.tsv: per rule, the number of jobs, mean and total wall seconds, and the largest max_rss; and per
actor the coding figures (recognition, compression with natural and semantic coordinates) and the displacement
error against the phantom's truth (`--summarize DIR` prints those alone for a run kept with `--keep DIR`). The cluster
projection multiplies each per-actor rule's mean time by its jobs per actor, and each per-take rule's by the takes
per actor.
"""

import argparse
import csv
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PER_TAKE = {"track", "transfer", "project"}
PER_RUN = {"phantom", "calibrate"}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--actors", type=int, default=10)
    p.add_argument("--expressions", nargs="+", default=["smile", "sad", "surprise", "anger", "disgust"])
    p.add_argument("--takes", type=int, default=5)
    p.add_argument("--size", default="640x512")
    p.add_argument("--nodes", type=int, default=3000)
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--cores", type=int, default=2)
    p.add_argument("--keep", type=Path, default=None, help="run in this folder and keep it")
    p.add_argument("--summarize", type=Path, default=None, metavar="DIR",
                   help="only print the coding and accuracy summary of a run kept in DIR")
    args = p.parse_args()
    if args.summarize:
        summarize(args.summarize)
        return
    work = args.keep or Path(tempfile.mkdtemp(prefix="facemodes-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    for item in ("Snakefile", "workflow", "scripts", "envs", "profiles", "config", "src"):
        src = ROOT / item
        if not (work / item).exists():
            (shutil.copytree if src.is_dir() else shutil.copy)(src, work / item)
    w, h = (int(v) for v in args.size.split("x"))
    actors = ", ".join(f"actor{i + 1}" for i in range(args.actors))
    (work / "config" / "config.yaml").write_text(
        f"face: {{actors: [{actors}]}}\n"
        f"phantom: {{takes: {args.takes}, image_size: [{w}, {h}], expressions: [{', '.join(args.expressions)}]}}\n"
        f"repair: {{target_nodes: {args.nodes}}}\nmodes: {{n_modes: {args.modes}}}\n"
        "thickness: {up: [0, -1, 0], front: [0, 0, -1]}\n")
    snakemake = str(Path(sys.executable).parent / "snakemake")
    started = time.perf_counter()
    subprocess.run([snakemake, "--cores", str(args.cores), "--quiet"], cwd=work, check=True)
    wall = time.perf_counter() - started
    rules = defaultdict(list)
    for tsv in (work / "benchmarks").rglob("*.tsv"):
        rule = tsv.relative_to(work / "benchmarks").parts[0].removesuffix(".tsv")
        with open(tsv) as f:
            row = next(csv.DictReader(f, delimiter="\t"))
        rules[rule].append((float(row["s"]), float(row["max_rss"]) if row["max_rss"] != "NA" else 0.0))
    n_takes = len(args.expressions) * args.takes
    print(f"{args.actors} actors x {len(args.expressions)} expressions x {args.takes} takes, {w}x{h}, "
          f"{args.nodes} nodes, {args.modes} modes, {args.cores} cores: wall {wall / 60:.1f} min ({work})")
    print(f"{'rule':22s} {'jobs':>5s} {'mean s':>8s} {'total s':>8s} {'max rss MB':>10s}")
    per_actor = 0.0
    for rule, rows in sorted(rules.items()):
        times = [r[0] for r in rows]
        mean = sum(times) / len(times)
        print(f"{rule:22s} {len(rows):5d} {mean:8.1f} {sum(times):8.1f} {max(r[1] for r in rows):10.0f}")
        if rule not in PER_RUN:
            per_actor += mean * (n_takes if rule in PER_TAKE else 1)
    print(f"benchmarked rules per actor: {per_actor:.0f} core-seconds; 1,000 actors: {1000 * per_actor / 3600:.0f} "
          f"core-hours, e.g. {1000 * per_actor / 3600 / 100:.1f} h on 100 cores (rules without a benchmark file, "
          f"each a few seconds, not counted)")
    summarize(work)
    if args.keep is None:
        shutil.rmtree(work)


def summarize(work: Path):
    """Per actor, from the run's results: leave-one-take-out recognition, the median relative error (mass norm)
    with k natural and k semantic coordinates, and the displacement error against the phantom's truth."""
    import h5py
    import numpy as np

    from facemodes.coding import projection as coding
    from facemodes.io.displacements import read_displacements
    from facemodes.io.modes import read_modes

    print(f"{'actor':10s} {'LOTO':>6s} {'natural k=10':>13s} {'k=50':>6s} {'semantic k=E':>13s} {'k=10':>6s} "
          f"{'valid':>6s} {'displacement RMS mm':>20s}   (E: the number of expressions; errors are medians)")
    for actor in sorted((p.parent for p in (work / "results").glob("*/modes.h5")), key=lambda p: p.name):
        basis = read_modes(actor / "modes.h5")
        d = read_displacements(actor / "displacements.h5", n_vertices=len(basis.vertices))
        M = basis.mass_translational
        with h5py.File(actor / "semantic.h5") as f:
            semantic, n_expressions = f["shapes"][()], len(f["expressions"])
        ks = [min(k, basis.n_modes) for k in (10, 50)]
        _, natural = coding.truncation_error(basis.shapes, M, d.displacement, d.valid, ks)
        _, sem = coding.truncation_error(semantic, M, d.displacement, d.valid, [n_expressions, 10])
        loto = (actor / "recognition.csv").read_text().splitlines()[0].split()[-1]
        errors = []
        accuracy = actor / "accuracy.csv"
        if accuracy.exists():
            with open(accuracy) as f:
                errors = [(float(r["rms_mm"]), int(r["n"])) for r in csv.DictReader(f)
                          if r["quantity"] == "displacement error"]
        rms = np.sqrt(sum(e * e * n for e, n in errors) / max(sum(n for _, n in errors), 1)) if errors else np.nan
        nat10, nat50, semE, sem10 = (f"{100 * np.median(e):.1f} %" for e in (*natural.T, *sem.T))
        print(f"{actor.name:10s} {100 * float(loto):5.0f} % {nat10:>13s} {nat50:>6s} {semE:>13s} {sem10:>6s} "
              f"{100 * d.valid.mean():5.0f} % {rms:20.4f}")


if __name__ == "__main__":
    main()
