"""Stereo video: a sequence take's left and right video files (any container and codec FFmpeg reads, through
OpenCV's FFmpeg backend), or two live cameras (an OpenCV device index, or a stream URL), read frame by frame as
8-bit grey pairs; and the phantom's writer (lossless FFV1 in Matroska, or MPEG-4 Part 2 in MP4). Layout:
docs/measurement-files.md."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

# OpenCV is imported where a video is opened or written: the workflow reads VIDEO_SUFFIXES at every start.
VIDEO_SUFFIXES = {".mkv", ".mp4", ".avi", ".mov", ".m4v", ".webm"}
# Two files' rates differ when they part by more than this (frames/s): the container's rate is a rational number
# that different muxers round differently.
RATE_TOLERANCE = 1e-3
CODECS = {"lossless": ("FFV1", ".mkv"), "mp4": ("mp4v", ".mp4")}


class VideoFileError(ValueError):
    """A video or camera that cannot be used; the message names it and what is wrong."""


def video_pair(folder) -> tuple[Path, Path] | None:
    """A sequence take's left.* and right.* video files in `folder`, or None when it holds neither; one side
    alone, or several of a side, is an error."""
    folder = Path(folder)
    found = [sorted(p for p in folder.glob(f"{side}.*") if p.suffix.lower() in VIDEO_SUFFIXES)
             for side in ("left", "right")]
    if not any(found):
        return None
    for side, paths in zip(("left", "right"), found):
        if len(paths) != 1:
            raise VideoFileError(f"{folder}: {'no' if not paths else 'more than one'} {side} video "
                                 f"({', '.join(p.name for p in paths) or side + '.mkv or .mp4'})")
    return found[0][0], found[1][0]


@dataclasses.dataclass
class Source:
    """One side's video: a file, or a camera (`live`: frames come as the camera makes them, with no known count)."""

    name: str
    capture: "cv2.VideoCapture"
    fps: float
    frames: int | None  # None: a camera or stream
    size: tuple[int, int]  # width, height px

    @classmethod
    def open(cls, source, live: bool = False) -> "Source":
        import cv2

        name = str(source)
        if not live and not Path(name).is_file():
            raise VideoFileError(f"{name}: no such video file")
        target = int(name) if live and name.isdigit() else name
        # One decoding thread: the reader shares two cores with the tracking, which uses both.
        params = [cv2.CAP_PROP_N_THREADS, 1]
        capture = (cv2.VideoCapture(target, cv2.CAP_ANY, params) if isinstance(target, int)
                   else cv2.VideoCapture(target, cv2.CAP_FFMPEG, params))
        if not capture.isOpened():
            what = "camera" if isinstance(target, int) else ("stream" if live else "video FFmpeg reads")
            raise VideoFileError(f"{name}: does not open (not a {what}{', or no camera at that index' if live else ''})")
        fps = float(capture.get(cv2.CAP_PROP_FPS))
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if not live and count <= 0:
            raise VideoFileError(f"{name}: no frames")
        return cls(name, capture, fps, None if live else count, size)

    def read(self) -> np.ndarray | None:
        import cv2

        ok, image = self.capture.read()
        if not ok or image is None:
            return None
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


class StereoVideo:
    """Two videos (files, or cameras with `live`) read as pairs of 8-bit grey frames, paired by index. Files are
    checked when opened: the same frame rate, frame count and size on both sides. A file frame that cannot be
    decoded before the end the container declares is an error naming the frame (the pairs before it were
    given)."""

    def __init__(self, left, right, live: bool = False):
        self.left = Source.open(left, live)
        try:
            self.right = Source.open(right, live)
        except VideoFileError:
            self.left.capture.release()
            raise
        self.live = live
        self.read_pairs = 0
        a, b = self.left, self.right
        problem = None
        if a.size != b.size:
            problem = f"{a.size[0]}x{a.size[1]} px against {b.size[0]}x{b.size[1]} px"
        elif not live and abs(a.fps - b.fps) > RATE_TOLERANCE:
            problem = f"{a.fps:g} frames/s against {b.fps:g} frames/s"
        elif not live and a.frames != b.frames:
            problem = f"{a.frames} frames against {b.frames} frames"
        if problem:
            self.close()
            raise VideoFileError(f"{a.name} and {b.name}: {problem}; a stereo pair's videos must match")
        if not live and not a.fps > 0:
            self.close()
            raise VideoFileError(f"{a.name}: no frame rate in the container")

    @property
    def fps(self) -> float:
        return self.left.fps

    @property
    def frames(self) -> int | None:
        return self.left.frames

    @property
    def size(self) -> tuple[int, int]:
        return self.left.size

    def read(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The next pair, or None after a file's last frame; VideoFileError for a file's frame that cannot be
        decoded, or a camera or stream that stops."""
        if self.frames is not None and self.read_pairs >= self.frames:
            return None
        left, right = self.left.read(), self.right.read()
        if left is None or right is None:
            side = self.left.name if left is None else self.right.name
            if self.frames is not None:
                raise VideoFileError(f"{side}: frame {self.read_pairs + 1} of {self.frames} cannot be decoded")
            raise VideoFileError(f"{side}: the stream stopped after {self.read_pairs} frames")
        self.read_pairs += 1
        return left, right

    def __iter__(self):
        while (pair := self.read()) is not None:
            yield pair

    def close(self) -> None:
        for side in (getattr(self, "left", None), getattr(self, "right", None)):
            if side is not None:
                side.capture.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_video(path, frames, fps: float, codec: str = "lossless") -> None:
    """8-bit grey frames (an iterable of (h, w) arrays) as one video file at `fps` frames/s: codec 'lossless'
    (FFV1, Matroska: every grey level kept) or 'mp4' (MPEG-4 Part 2: small files, lossy), written atomically."""
    import cv2

    from .atomic import replacing

    fourcc, _ = CODECS[codec]
    with replacing(path) as tmp:
        writer = None
        try:
            for frame in frames:
                frame = np.asarray(frame, np.uint8)
                if writer is None:
                    writer = cv2.VideoWriter(str(tmp), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*fourcc), fps,
                                             (frame.shape[1], frame.shape[0]), isColor=False)
                    if not writer.isOpened():
                        raise OSError(f"{path}: OpenCV's FFmpeg cannot write {fourcc} video here")
                writer.write(frame)
        finally:
            if writer is not None:
                writer.release()
