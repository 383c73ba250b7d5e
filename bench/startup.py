"""What every facemodes command pays before it starts: `facemodes --help`, against importing the libraries it needs.

    python bench/startup.py [--runs 7]

Runs each command in a fresh interpreter `--runs` times and prints the median and the range of the wall time (s):
`facemodes --help` (the command-line parser, with every option's default read from the schema) and
`python -c "import numpy, scipy.sparse, h5py, meshio, cv2"` (the floor no facemodes command goes below).
"""

import argparse
import shutil
import statistics
import subprocess
import sys
import time


def wall_times(command, runs):
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - started)
    return times


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=7)
    args = p.parse_args()
    facemodes = shutil.which("facemodes") or sys.exit("facemodes is not on PATH (activate .venv)")
    commands = {"facemodes --help": [facemodes, "--help"],
                "import numpy, scipy.sparse, h5py, meshio, cv2": [
                    sys.executable, "-c", "import numpy, scipy.sparse, h5py, meshio, cv2"]}
    for label, command in commands.items():
        times = wall_times(command, args.runs)
        print(f"{label}: median {statistics.median(times):.2f} s (range {min(times):.2f}-{max(times):.2f} s, "
              f"{args.runs} runs)")


if __name__ == "__main__":
    main()
