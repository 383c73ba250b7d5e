"""Reading a stereo stream live: a reader thread takes frames as the source gives them (a camera as it makes
them, a video file at its own rate) into a slot that holds one pair; the main thread reads the newest pair, so a
frame it cannot keep up with is replaced by the next one and counted as dropped, never queued.

`facemodes live` is read_live(); docs/live.md."""

from __future__ import annotations

import contextlib
import dataclasses
import threading
import time

import numpy as np

from ..coding.projection import NEUTRAL
from ..config import default
from ..io.video import StereoVideo
from .reading import FrameReader, Reading


@dataclasses.dataclass
class Frame:
    index: int  # 0-based in the source
    time_s: float  # the source's time of the frame: index / fps for a file, since the first frame for a camera
    read_at: float  # time.perf_counter() when it was read
    pair: tuple


class _Slot:
    """The newest frame read and not yet taken (one at most): put() replaces it and counts what it replaced; with
    keep_every, the reader reads a frame only when the reading thread asks for one, and none is replaced."""

    def __init__(self, keep_every: bool = False):
        self.frame, self.done, self.error, self.dropped = None, False, None, 0
        self.waiting = False  # the reading thread waits in take()
        self.keep_every = keep_every  # the reader waits to be asked (wait_for_request): no frame dropped
        self.cond = threading.Condition()

    def wait_for_request(self, stop: threading.Event) -> None:
        """With keep_every: until the reading thread asks for a frame (the next is read only then, so that its
        latency is its own reading's)."""
        with self.cond:
            while self.keep_every and (self.frame is not None or not self.waiting) and not stop.is_set():
                self.cond.wait(0.1)

    def put(self, frame: Frame) -> None:
        with self.cond:
            if self.frame is not None:
                self.dropped += 1
            self.frame = frame
            self.cond.notify_all()

    def finish(self, error: Exception | None = None) -> None:
        with self.cond:
            self.done, self.error = True, error
            self.cond.notify_all()

    def take(self) -> Frame | None:
        """The newest frame, waiting for one; None when the source has ended and every frame was taken."""
        with self.cond:
            self.waiting = True
            self.cond.notify_all()
            while self.frame is None and not self.done:
                self.cond.wait()
            frame, self.frame, self.waiting = self.frame, None, False
            return frame


@dataclasses.dataclass
class LiveSummary:
    frames_read: int
    frames_coded: int
    dropped: int
    seconds: float  # from the first frame read to the last reading published
    latency_s: np.ndarray  # (frames_coded,) from a frame's read to its publication
    error: Exception | None  # what stopped the source early, if anything
    interrupted: bool = False  # ended by Ctrl-C

    @property
    def rate_hz(self) -> float:
        return self.frames_coded / self.seconds if self.seconds > 0 else float("nan")

    def lines(self) -> list[str]:
        said = [f"{self.frames_coded} of {self.frames_read} frames read and published in {self.seconds:.1f} s: "
                f"{self.rate_hz:.2f} frames/s; {self.dropped} dropped (newer ones came while they waited)"
                + ("; ended by Ctrl-C" if self.interrupted else "")]
        if len(self.latency_s):
            ms = 1000 * self.latency_s
            said.append(f"latency from frame read to publication: median {np.median(ms):.0f} ms, p90 "
                        f"{np.percentile(ms, 90):.0f} ms, max {ms.max():.0f} ms")
        return said


def _read_source(stream: StereoVideo, slot: _Slot, paced: bool, max_frames: int | None, stop: threading.Event):
    """The reader thread: every pair of the source into the slot, a file's at its frame rate when `paced`."""
    try:
        start = time.perf_counter()
        index = 0
        while not stop.is_set() and (max_frames is None or index < max_frames):
            if paced and stream.fps > 0:
                wait = start + index / stream.fps - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            slot.wait_for_request(stop)
            pair = stream.read()
            if pair is None:
                break
            now = time.perf_counter()
            time_s = index / stream.fps if not stream.live and stream.fps > 0 else now - start
            slot.put(Frame(index, time_s, now, pair))
            index += 1
        slot.finish()
    except Exception as exc:  # a frame that cannot be decoded, a camera gone: the readings so far stand
        slot.finish(exc)


@contextlib.contextmanager
def single_threaded_pools():
    """numpy's BLAS and OpenCV's thread pools at one thread each, for the reading: numba's kernels use both cores,
    a frame's BLAS and OpenCV calls are too small to share, and their pools' idle threads spin beside numba's
    (docs/live.md). Without threadpoolctl (threads.on_one_thread), only OpenCV's pool is."""
    import cv2

    from ..threads import on_one_thread

    opencv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with on_one_thread(user_api="blas"):
            yield
    finally:
        cv2.setNumThreads(opencv_threads)


def run(stream: StereoVideo, reader: FrameReader, publish, paced: bool = True,
        max_frames: int | None = None) -> LiveSummary:
    """Every frame the reader keeps up with, read and published (`publish(frame, reading, latency_s)`); the rest
    dropped and counted. `paced`: a video file played at its rate (a camera always is); else a file's every frame
    is read, each when the one before has been published."""
    slot, stop = _Slot(keep_every=not paced and not stream.live), threading.Event()
    thread = threading.Thread(target=_read_source, args=(stream, slot, paced and not stream.live, max_frames, stop),
                              name="facemodes-live-reader", daemon=True)
    latencies, first = [], None
    read = 0
    interrupted = False
    thread.start()
    try:
        while (frame := slot.take()) is not None:
            first = frame.read_at if first is None else first
            read = frame.index + 1
            reading: Reading = reader.read(*frame.pair, frame.time_s)
            latency = time.perf_counter() - frame.read_at
            publish(frame, reading, latency)
            latencies.append(latency)
    except KeyboardInterrupt:  # how a camera's reading is ended: the summary still comes
        interrupted = True
    finally:
        stop.set()
        thread.join(timeout=5)  # (a camera that hangs in a read: the daemon thread is left to it)
    seconds = time.perf_counter() - first if first is not None else 0.0
    return LiveSummary(max(read, stream.read_pairs), len(latencies), slot.dropped, seconds,
                       np.array(latencies), slot.error, interrupted)


def read_live(rig_path, neutral_dir, modes_path, left, right, cameras: bool = False, statistics_path=None,
              surface_path=None, lsl_name: str | None = "facemodes", json_out=None, paced: bool = True,
              max_frames: int | None = None, max_points: int = default("live.points"),
              n_modes: int = default("live.n_modes"), sparse: bool = default("live.sparse_subsets"),
              energy: float = default("coding.energy"),
              radius: int = default("measure.subset_radius_px"), zncc_min: float = default("measure.zncc_min"),
              max_distance_mm: float = default("repair.max_distance_mm"), wait_s: float = 0.0,
              log=None) -> LiveSummary:
    """`facemodes live`: a stereo stream (two video files, or with `cameras` two OpenCV cameras by index or URL)
    read frame by frame against the actor's measured neutral, on its FE surface (`surface_path`, default face.ply
    beside the modes file) in its modes; each reading published on an LSL outlet named `lsl_name` (None: none)
    and as a JSON line on `json_out` (a text stream, or None); with `wait_s`, the reading starts when an LSL inlet
    has connected, or after that many seconds. A source that stops early, or a file frame that
    cannot be decoded, ends the reading with an error that says how many frames were published before it."""
    from pathlib import Path

    from ..io.fe_surface import read_filled_flags
    from ..io.modes import read_modes
    from ..io.neutral import MeasurementError
    from ..io.statistics import read_statistics
    from ..measure.track import rig_and_neutral
    from .outlets import LslOutlet, json_line

    say = log or (lambda message: None)
    rig, neutral, neutral_left = rig_and_neutral(rig_path, neutral_dir)
    basis = read_modes(modes_path)
    surface_path = Path(modes_path).with_name("face.ply") if surface_path is None else Path(surface_path)
    filled = read_filled_flags(surface_path)
    if len(filled) != len(basis.vertices):
        raise ValueError(f"{surface_path}: {len(filled)} nodes, but the modes in {modes_path} have "
                         f"{len(basis.vertices)}: not the FE surface of these modes")
    statistics = read_statistics(statistics_path) if statistics_path is not None else None
    reader = FrameReader(rig, neutral, neutral_left, basis, filled, statistics, max_points, n_modes, energy, radius,
                         zncc_min, max_distance_mm, sparse)
    stream = StereoVideo(left, right, live=cameras)
    with stream:
        w, h = stream.size
        if (h, w) != neutral_left.shape:
            raise MeasurementError(f"{left}: {w}x{h} px, but the neutral in {neutral_dir} is "
                                   f"{neutral_left.shape[1]}x{neutral_left.shape[0]} px")
        say(f"reading {reader.points} neutral points (the grid's rows and columns at stride {reader.stride:.2f}, for "
            f"{max_points} at most{'; subsets on their checkerboard pixels' if sparse else ''}), "
            f"{reader.n_coordinates} coordinates"
            + (f", {len(statistics.expressions)} expressions and the neutral" if statistics else "")
            + f"; source {stream.size[0]}x{stream.size[1]} px at {stream.fps:g} frames/s"
            + (f", {stream.frames} frames" if stream.frames else ""))
        expressions = [*statistics.expressions, NEUTRAL] if statistics else []
        outlet = None
        if lsl_name:
            outlet = LslOutlet(lsl_name, reader.n_coordinates, expressions, stream.fps,
                               f"facemodes-{Path(neutral_dir).resolve()}")
            if wait_s > 0:
                say(f"LSL stream {lsl_name!r}: " + ("an inlet connected" if outlet.wait(wait_s) else
                                                   f"no inlet after {wait_s:g} s; reading anyway"))
        offset = outlet.clock() - time.perf_counter() if outlet else 0.0

        def publish(frame: Frame, reading: Reading, latency_s: float) -> None:
            if outlet:
                outlet.push(reading, frame.read_at + offset)
            if json_out is not None:
                print(json_line(frame.index + 1, frame.time_s, reading, latency_s), file=json_out, flush=True)

        try:
            with single_threaded_pools():
                summary = run(stream, reader, publish, paced=paced, max_frames=max_frames)
        finally:
            if outlet:
                outlet.close()
    for line in summary.lines():
        say(line)
    if summary.error is not None:
        raise MeasurementError(f"{summary.error}; {summary.frames_coded} frames were read and published before it")
    return summary
