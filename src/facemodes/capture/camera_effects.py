"""What real cameras add to the phantom's clean images: vignetting, a gamma curve, low contrast, lens blur, more
sensor noise, JPEG compression (docs/phantom.md). All off by default; each image's effects are seeded by the
session's seed and the image's own name, so that the same settings give the same images.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class CameraEffects:
    vignetting: float = 0.0  # brightness lost at the image's corners, relative (cos^4-like fall-off); 0 = none
    gamma: float = 1.0  # the camera's tone curve: grey = 255 (grey / 255) ** (1 / gamma); 1 = linear
    contrast: float = 1.0  # grey levels scaled about the image's mean (0.7: low-contrast skin); 1 = unchanged
    lens_blur_px: float = 0.0  # Gaussian lens blur, standard deviation px, on top of the phantom's own 0.5 px
    noise: float = 0.0  # sensor noise added after the tone curve, grey levels (standard deviation)
    jpeg_quality: int | None = None  # JPEG compression at this quality (1-100); None = lossless

    @property
    def off(self) -> bool:
        return self == CameraEffects()

    def as_dict(self) -> dict:
        return asdict(self)


# The "realistic" camera: the settings a quick test of a real rig's images suggested.
REALISTIC = CameraEffects(vignetting=0.3, gamma=2.2, contrast=0.7, lens_blur_px=0.7, noise=3.0, jpeg_quality=85)


def apply(image: np.ndarray, effects: CameraEffects, seed: int, name: str) -> np.ndarray:
    """The 8-bit image as the camera with these effects records it; `name` (e.g. the image's path in the
    session) seeds its noise together with `seed`."""
    if effects.off:
        return image
    x = image.astype(np.float64) / 255.0
    h, w = x.shape
    if effects.lens_blur_px > 0:
        x = cv2.GaussianBlur(x, (0, 0), effects.lens_blur_px)
    if effects.vignetting > 0:
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
        x = x * (1.0 - effects.vignetting * r2 * (2.0 - r2))  # smooth, flat at the centre, full at the corners
    if effects.contrast != 1.0:
        x = x.mean() + effects.contrast * (x - x.mean())
    if effects.gamma != 1.0:
        x = np.clip(x, 0.0, 1.0) ** (1.0 / effects.gamma)
    x = 255.0 * x
    if effects.noise > 0:
        rng = np.random.default_rng([seed, 13, zlib.crc32(name.encode())])
        x = x + effects.noise * rng.standard_normal(x.shape)
    out = np.clip(np.rint(x), 0, 255).astype(np.uint8)
    if effects.jpeg_quality is not None:
        ok, data = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(effects.jpeg_quality)])
        out = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    return out


# The configuration's phantom keys that are camera options (its `noise` is the phantom's own sensor noise, not the
# camera's extra noise, and stays there).
OPTIONS = ("vignetting", "gamma", "contrast", "lens_blur_px", "jpeg_quality")


def from_config(phantom: dict, **overrides) -> CameraEffects:
    """The effects of the configuration's phantom section: its `camera` preset ("realistic" or None), the camera
    options (OPTIONS) that differ from their defaults over it, and `overrides` (values given over both, at any
    value; jpeg_quality=None: lossless)."""
    preset = phantom.get("camera")
    if preset not in (None, "realistic"):
        raise ValueError(f"phantom.camera {preset!r}: expected 'realistic' or null")
    values = (REALISTIC if preset == "realistic" else CameraEffects()).as_dict()
    defaults = CameraEffects().as_dict()
    for key in OPTIONS:
        if key in phantom and phantom[key] != defaults[key]:
            values[key] = phantom[key]
    values.update(overrides)
    return CameraEffects(**values)
