"""What every facemodes command pays before it starts: `facemodes --help`, against importing the libraries it needs;
and what every Snakemake run of the workflow pays (each SLURM job pays it twice: the job, then its step).

    python bench/startup.py [--runs 7]

Runs each command in a fresh interpreter `--runs` times and prints the median and the range of the wall time (s):
`facemodes --help` (the command-line parser, with every option's default read from the schema),
`python -c "import numpy, scipy.sparse, h5py, meshio, cv2"` (the floor no facemodes command goes below) and
`snakemake --dry-run` of the checkout's workflow on its embedded dataset (parsing the workflow, validating the
configuration, every rule's code inputs, the DAG).
"""

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def wall_times(command, runs):
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
        times.append(time.perf_counter() - started)
    return times


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=7)
    args = p.parse_args()
    facemodes = shutil.which("facemodes") or sys.exit("facemodes is not on PATH (activate .venv)")
    commands = {"facemodes --help": [facemodes, "--help"],
                "import numpy, scipy.sparse, h5py, meshio, cv2": [
                    sys.executable, "-c", "import numpy, scipy.sparse, h5py, meshio, cv2"],
                "snakemake --dry-run (the workflow's start)": [
                    shutil.which("snakemake") or sys.exit("snakemake is not on PATH (activate .venv)"), "--dry-run",
                    "--cores", "1"]}
    for label, command in commands.items():
        times = wall_times(command, args.runs)
        print(f"{label}: median {statistics.median(times):.2f} s (range {min(times):.2f}-{max(times):.2f} s, "
              f"{args.runs} runs)")


if __name__ == "__main__":
    main()
