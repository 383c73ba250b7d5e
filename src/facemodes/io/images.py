"""Images: a view's left and right images found in its folder and read as 8-bit grey (PNG, JPEG or TIFF; a
multi-page TIFF is a burst of frames of one view, averaged). Layout: docs/measurement-files.md."""

from __future__ import annotations

import os
import struct
import warnings
from pathlib import Path

import cv2
import numpy as np

from .rig import Rig

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".tif", ".tiff"}
BURST_CHUNK = 4  # frames of a burst decoded at a time


class ImageFileError(ValueError):
    """An image that cannot be used; the message names the file and what is wrong."""


def write_image(path, image: np.ndarray, params=()) -> None:
    """An image (grey, or BGR as OpenCV holds it) as PNG, JPEG or TIFF by the path's suffix (OpenCV's imwrite
    `params`, e.g. PNG compression), atomically."""
    from .atomic import replacing

    with replacing(path) as tmp:
        if not cv2.imwrite(str(tmp), image, list(params)):
            raise OSError(f"{path}: the image could not be written")


def read_grey(path: Path) -> np.ndarray:
    """An 8-bit grey image from PNG, JPEG or TIFF, 8 or 16 bit (16-bit scaled to its own range). A multi-page TIFF
    is a burst of frames of one view (a held pose, a still rig): their mean, whose sensor noise is 1 / sqrt(frames)
    of one frame's (docs/measurement-files.md). A burst is decoded a few frames at a time into one running sum, so the
    memory it needs does not grow with its length. Its header is checked first (check_image_file): a frame of more
    than MAX_IMAGE_PIXELS, or a file cut short, is refused before anything is decoded."""
    check_image_file(path)
    # OpenCV's own log lines on a file it cannot decode would come before, and only repeat, the error raised here.
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        return _read_grey(path)
    except cv2.error as exc:  # OpenCV's own limits (CV_IO_MAX_IMAGE_PIXELS) and its decoders' failures
        why = getattr(exc, "err", "") or " ".join(str(exc).split())
        if "CV_IO_MAX_IMAGE_PIXELS" in why:
            why = "more pixels than OpenCV decodes, CV_IO_MAX_IMAGE_PIXELS"
        raise ImageFileError(f"{path}: not a readable image ({why})") from None
    finally:
        cv2.utils.logging.setLogLevel(level)


def _read_grey(path: Path) -> np.ndarray:
    try:
        pages = cv2.imcount(str(path)) if Path(path).suffix.lower() in (".tif", ".tiff") else 1
    except cv2.error:
        pages = 0
    if pages <= 1:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ImageFileError(f"{path}: missing or not a readable image{_unreadable(path)}")
        image = _grey_frame(path, image)
        return cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8) if image.dtype == np.uint16 else image
    total, first = None, None
    for start in range(0, pages, BURST_CHUNK):
        ok, frames = cv2.imreadmulti(str(path), start, min(BURST_CHUNK, pages - start), flags=cv2.IMREAD_UNCHANGED)
        if not ok or not frames:
            raise ImageFileError(f"{path}: frame {start + 1} of {pages} is missing or not readable")
        for i, image in enumerate(frames, start + 1):
            image = _grey_frame(path, image)
            if first is None:
                first, total = image, np.zeros(image.shape, np.float64)
            elif (image.shape, image.dtype) != (first.shape, first.dtype):
                raise ImageFileError(f"{path}: frame {i} is {image.shape[1]}x{image.shape[0]} px {image.dtype}, "
                                       f"frame 1 {first.shape[1]}x{first.shape[0]} px {first.dtype}: a burst's "
                                       f"frames must match")
            total += image
    total /= pages  # in place: the mean
    if first.dtype == np.uint16:
        total = cv2.normalize(total, None, 0, 255, cv2.NORM_MINMAX)
    return np.rint(total, out=total).astype(np.uint8)


# A frame's pixels at most: decoding allocates them all (and three channels of them for a colour image) before any
# check on what was decoded; a stereo camera's frame is well below this.
MAX_IMAGE_PIXELS = 100_000_000


def check_image_file(path, max_pixels: int = MAX_IMAGE_PIXELS) -> list[tuple[int, int]]:
    """Each frame's (width, height) from the file's header (image_frames), nothing decoded; ImageFileError naming
    the file when it is missing or empty, cut short, or has a frame of more than `max_pixels`."""
    frames = image_frames(path)
    for i, (w, h) in enumerate(frames, 1):
        if w * h > max_pixels:
            frame = f"frame {i} of {len(frames)} is " if len(frames) > 1 else ""
            raise ImageFileError(f"{path}: {frame}{w}x{h} px ({w * h / 1e6:.0f} megapixels, by its header), over "
                                 f"the {max_pixels / 1e6:g} megapixels an image may have here: crop or scale it")
    return frames


def image_frames(path) -> list[tuple[int, int]]:
    """The (width, height) of each frame the file declares, by Pillow from its headers, no pixels decoded (a
    JPEG's are, to see it whole: OpenCV decodes a cut JPEG as grey below the cut, saying nothing); [] for a
    format Pillow does not know (OpenCV decodes it, or says it cannot). ImageFileError naming the file when it is
    missing, empty, cut short or broken."""
    from PIL import Image, UnidentifiedImageError

    try:
        if os.stat(path).st_size == 0:
            raise ImageFileError(f"{path}: missing or not a readable image (empty: 0 bytes)")
        # Pillow's own pixel limit off while the headers are read (they allocate nothing): the limit here is
        # check_image_file's, said with the size.
        limit, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # Pillow's words on a broken file: the error below says it once
                return _frame_sizes(Image.open(path))
        finally:
            Image.MAX_IMAGE_PIXELS = limit
    except UnidentifiedImageError:
        kind = _kind(path)
        if kind:
            raise ImageFileError(f"{path}: not a readable image (a {kind} whose headers cannot be read: cut short or "
                                 "broken)") from None
        return []
    except ImageFileError:
        raise
    except FileNotFoundError as exc:
        raise ImageFileError(f"{path}: missing or not a readable image ({exc.strerror})") from None
    except (OSError, EOFError, SyntaxError, ValueError, struct.error) as exc:  # Pillow's words for a broken file
        raise ImageFileError(f"{path}: not a readable image (cut short or broken: {' '.join(str(exc).split())})") \
            from None


_MAGIC = {b"\x89PNG\r\n\x1a\n": "PNG", b"\xff\xd8\xff": "JPEG", b"II*\x00": "TIFF", b"MM\x00*": "TIFF",
          b"II+\x00": "TIFF", b"MM\x00+": "TIFF"}


def _start(path) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(16)
    except OSError:
        return b""


def _frame_sizes(image) -> list[tuple[int, int]]:
    with image:
        sizes = []
        for frame in range(getattr(image, "n_frames", 1)):
            image.seek(frame)
            sizes.append(image.size)
        if image.format == "PNG":
            image.verify()  # every chunk's checksum, to the end: a cut PNG fails here
        elif image.format == "JPEG" and sizes[0][0] * sizes[0][1] <= MAX_IMAGE_PIXELS:
            image.load()
        return sizes


def _kind(path) -> str | None:
    """PNG, JPEG or TIFF by the file's first bytes, or None."""
    start = _start(path)
    return next((kind for magic, kind in _MAGIC.items() if start.startswith(magic)), None)


def _unreadable(path) -> str:
    """Why OpenCV could not read an image, where its first bytes say: ' (...)', or ''."""
    start = _start(path)
    return f" (not a PNG, JPEG or TIFF image: it starts {start[:8]!r})" if start and not _kind(path) else ""


def _grey_frame(path, image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if image.dtype not in (np.uint8, np.uint16):
        raise ImageFileError(f"{path}: {image.dtype} pixels; expected 8 or 16 bit")
    return image


def view_images(folder) -> tuple[Path, Path]:
    """A view's folder (a take's, the neutral's): its left and right images, each left.* / right.* of any image
    suffix (a multi-page TIFF is a burst of frames, averaged when read); none or several of a side is an error."""
    folder = Path(folder)
    found = []
    for side in ("left", "right"):
        paths = sorted(p for p in folder.glob(f"{side}.*") if p.suffix.lower() in IMAGE_SUFFIXES)
        if len(paths) != 1:
            raise ImageFileError(f"{folder}: {'no' if not paths else 'more than one'} {side} image "
                                   f"({', '.join(p.name for p in paths) or side + '.png, .jpg or .tif'})")
        found.append(paths[0])
    return found[0], found[1]


def read_image_pair(left_path, right_path, rig: Rig | None = None, rig_path="rig") -> tuple[np.ndarray, np.ndarray]:
    """Both images of a view, grey 8 bit; refused when missing, unreadable, of different sizes, or of another
    resolution than the rig's."""
    images = [read_grey(path) for path in (left_path, right_path)]
    for path, image in zip((left_path, right_path), images):
        # A black or constant image has nothing to correlate: say so, not what the matcher makes of it.
        low, high = np.percentile(image[::4, ::4], [1, 99])
        if high - low < 10:
            raise ImageFileError(f"{path}: almost uniform (grey levels {low:.0f} to {high:.0f} on 98 % of it): a "
                                   f"black or constant image has no texture to match (exposure, lens cap, lights?)")
    (h1, w1), (h2, w2) = images[0].shape, images[1].shape
    if (h1, w1) != (h2, w2):
        raise ImageFileError(f"{left_path} is {w1}x{h1} px but {right_path} is {w2}x{h2} px")
    if rig is not None and tuple(rig.image_size) != (w1, h1):
        w, h = rig.image_size
        raise ImageFileError(f"{left_path} is {w1}x{h1} px but the rig file {rig_path} was calibrated at {w}x{h} px")
    return images[0], images[1]



def sequence_frames(folder) -> list[tuple[Path, Path]]:
    """A sequence take's folder: its left/ and right/ folders of numbered frames, paired (paired_frames)."""
    folder = Path(folder)
    for side in ("left", "right"):
        if not (folder / side).is_dir():
            raise ImageFileError(f"{folder}: no {side}/ folder of frames (a sequence take holds left/ and right/)")
    return paired_frames(folder / "left", folder / "right", folder)


def paired_frames(left_folder, right_folder, name=None) -> list[tuple[Path, Path]]:
    """Two folders of numbered frames (any image suffix; the number is the last run of digits in the name), paired
    by number in order. Refused in one line (naming `name`, default the folders): a folder without numbered
    frames, a frame number twice in a folder, or a frame one side has and the other has not."""
    import re

    sides = []
    for folder in (Path(left_folder), Path(right_folder)):
        numbered = {}
        for p in sorted(folder.iterdir()) if folder.is_dir() else []:
            found = re.findall(r"\d+", p.stem)
            if p.suffix.lower() not in IMAGE_SUFFIXES or not found:
                continue
            number = int(found[-1])
            if number in numbered:
                raise ImageFileError(f"{folder}: frame {number} twice ({numbered[number].name}, {p.name})")
            numbered[number] = p
        if not numbered:
            raise ImageFileError(f"{folder}: no numbered frames (frame000001.png, ...)")
        sides.append(numbered)
    left, right = sides
    unpaired = sorted(set(left) ^ set(right))
    if unpaired:
        n = unpaired[0]
        has, lacks = ("left", "right") if n in left else ("right", "left")
        where = name or f"{left_folder} and {right_folder}"
        raise ImageFileError(f"{where}: {len(left)} left and {len(right)} right frames; frame {n} is in {has}/ "
                             f"but not in {lacks}/ ({len(unpaired)} unpaired)")
    return [(left[n], right[n]) for n in sorted(left)]
