"""Images: a view's left and right images found in its folder and read as 8-bit grey (PNG, JPEG or TIFF; a
multi-page TIFF is a burst of frames of one view, averaged). Layout: docs/measurement-files.md."""

from __future__ import annotations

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
    memory it needs does not grow with its length."""
    try:
        pages = cv2.imcount(str(path)) if Path(path).suffix.lower() in (".tif", ".tiff") else 1
    except cv2.error:
        pages = 0
    if pages <= 1:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ImageFileError(f"{path}: missing or not a readable image")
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

