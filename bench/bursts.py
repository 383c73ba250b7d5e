"""Reading a burst of frames (a multi-page TIFF, averaged when read): time and peak memory against its length.

    python bench/bursts.py [--size 2448x2048] [--frames 1 16 64] [--depth 8]

Writes one burst of random frames per length into a temporary folder, then reads it with the measurement stage's
reader (`facemodes.io.images.read_grey`) in a child process of its own, so that the peak memory (max RSS)
printed is that read's: the interpreter, numpy and OpenCV included (the 1-frame line is that floor). The peak
memory (max RSS) counts the file's pages that libtiff maps while it decodes; the anonymous peak (sampled every
millisecond) is what the reader itself holds.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

# The child samples its anonymous memory (RssAnon: not the file's pages, which libtiff maps and the kernel can
# drop) every millisecond while it reads, and prints the peak in kB.
CHILD = """
import sys, threading
from facemodes.io.images import read_grey
peak, done = [0], threading.Event()
def sample():
    while not done.is_set():
        for line in open("/proc/self/status"):
            if line.startswith("RssAnon:"):
                peak[0] = max(peak[0], int(line.split()[1]))
        done.wait(0.001)
thread = threading.Thread(target=sample)
thread.start()
read_grey(sys.argv[1])
done.set()
thread.join()
print(peak[0])
"""


def write_burst(path: Path, width: int, height: int, frames: int, depth: int) -> None:
    rng = np.random.default_rng(0)
    dtype, top = (np.uint8, 256) if depth == 8 else (np.uint16, 65536)
    pages = [rng.integers(0, top, (height, width), dtype=dtype) for _ in range(frames)]
    ok = cv2.imwrite(str(path), pages[0]) if frames == 1 else cv2.imwritemulti(str(path), pages)
    if not ok:
        raise SystemExit(f"{path}: OpenCV could not write the burst")


def read_in_child(path: Path) -> tuple[float, float, float]:
    """(wall seconds, peak memory MiB, peak anonymous memory MiB) of one read in a fresh interpreter."""
    started = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    anonymous = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    if status != 0:
        raise SystemExit(f"{path}: the read failed (status {status})")
    return time.perf_counter() - started, usage.ru_maxrss / 1024, int(anonymous) / 1024


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="2448x2048", help="frame size, WIDTHxHEIGHT px")
    p.add_argument("--frames", type=int, nargs="+", default=[1, 16, 64])
    p.add_argument("--depth", type=int, choices=[8, 16], default=8, help="bits per pixel")
    args = p.parse_args()
    width, height = (int(x) for x in args.size.lower().split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        for frames in args.frames:
            path = Path(tmp) / f"burst{frames}.tif"
            write_burst(path, width, height, frames, args.depth)
            wall, rss, anonymous = read_in_child(path)
            print(f"{width}x{height} px {args.depth}-bit, {frames:3d} frames ({path.stat().st_size / 2**20:7.1f} MiB "
                  f"on disk): read in {wall:5.2f} s (interpreter start included), peak memory {rss:6.0f} MiB, "
                  f"of it anonymous {anonymous:6.0f} MiB")
            path.unlink()


if __name__ == "__main__":
    main()
