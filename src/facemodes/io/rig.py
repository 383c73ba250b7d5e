"""The rig file: a calibrated stereo rig as JSON (mm, px), with mrcal's camera models beside it when mrcal made it.
Layout: docs/rig-file.md. Convention: a point X of the left camera's frame is R X + T in the right camera's frame;
distortion is OpenCV's (4, 5 or 8 coefficients)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import replacing

RIG_FORMAT = "facemodes-rig"
RIG_VERSION = 1


class RigFileError(ValueError):
    """A rig file that cannot be used; the message names the file and the key."""


def cameramodel_path(rig_path, side: str) -> Path:
    """Where mrcal's model of one camera goes beside the rig file: RIG.left.cameramodel, RIG.right.cameramodel
    (RIG the rig file's name without its suffix, e.g. rig.json -> rig.left.cameramodel)."""
    rig_path = Path(rig_path)
    return rig_path.with_name(f"{rig_path.stem}.{side}.cameramodel")


@dataclass(frozen=True)
class Camera:
    """One camera of the rig: its matrix and OpenCV's distortion (k1 k2 p1 p2 [k3 [k4 k5 k6]])."""

    K: np.ndarray  # (3, 3) px
    dist: np.ndarray  # (4,), (5,) or (8,)


@dataclass
class Rig:
    """A calibrated stereo rig: a point X of the left camera's frame is R X + T in the right camera's (mm). What
    the calibration reports of itself (RMS, views, board, mrcal's models) rides along."""

    image_size: tuple[int, int]  # (width, height) px, both cameras
    left: Camera
    right: Camera
    R: np.ndarray  # (3, 3)
    T: np.ndarray  # (3,) mm
    backend: str = ""
    rms_px: float = float("nan")  # reprojection RMS of the board's corners
    epipolar_rms_px: float = float("nan")  # RMS vertical disparity of the corners once rectified
    board: dict | None = None
    views: list[dict] = field(default_factory=list)  # each board view: name, used, reason, ...
    mrcal: dict | None = None  # mrcal's report (its lens model, uncertainty, the .cameramodel file names)
    cameramodels: dict | None = None  # in memory only: mrcal's .cameramodel texts, that write_rig puts beside

    def __post_init__(self):
        self.image_size = (int(self.image_size[0]), int(self.image_size[1]))
        self.R = np.asarray(self.R, float).reshape(3, 3)
        self.T = np.asarray(self.T, float).ravel()

    @property
    def baseline_mm(self) -> float:
        return float(np.linalg.norm(self.T))

    def camera(self, side: str) -> Camera:
        return self.left if side == "left" else self.right

    def as_json(self) -> dict:
        """The rig file's content (docs/rig-file.md)."""
        out = {"format": RIG_FORMAT, "format_version": RIG_VERSION, "backend": self.backend,
               "image_size": list(self.image_size),
               **{side: {"K": np.asarray(c.K, float).tolist(), "dist": np.asarray(c.dist, float).ravel().tolist()}
                  for side, c in (("left", self.left), ("right", self.right))},
               "R": self.R.tolist(), "T": self.T.tolist(), "rms_px": _plain(self.rms_px),
               "epipolar_rms_px": _plain(self.epipolar_rms_px), "board": self.board, "views": self.views}
        if self.mrcal is not None:
            out["mrcal"] = self.mrcal
        return out

    @classmethod
    def from_json(cls, data, path="rig") -> "Rig":
        """The rig of a rig file's content, checked: a broken rig file is named with its key, not a cv2 error later."""
        if not isinstance(data, dict) or data.get("format") != RIG_FORMAT or data.get("format_version") != RIG_VERSION:
            raise RigFileError(f"{path}: not a facemodes rig file of version {RIG_VERSION}")
        dist = ((4,), (5,), (8,))
        values = {}
        for keys, shapes in ((("image_size",), ((2,),)), (("left", "K"), ((3, 3),)), (("left", "dist"), dist),
                             (("right", "K"), ((3, 3),)), (("right", "dist"), dist), (("R",), ((3, 3),)),
                             (("T",), ((3,),))):
            name = ".".join(keys)
            try:
                value = data
                for key in keys:
                    value = value[key]
                value = np.asarray(value, float)
            except (KeyError, IndexError, TypeError, ValueError) as exc:
                raise RigFileError(f"{path}: no usable {name} ({type(exc).__name__}: {exc})") from exc
            if value.shape not in shapes or not np.isfinite(value).all():
                raise RigFileError(f"{path}: {name} is {value.tolist()}; expected finite numbers of shape "
                                   + " or ".join("x".join(map(str, s)) for s in shapes))
            values[name] = value
        _check_rig_geometry(values, path)
        reported = {}
        for key in ("rms_px", "epipolar_rms_px"):  # what the calibration reports: null where it did not
            try:
                reported[key] = float("nan") if data.get(key) is None else float(data[key])
            except (TypeError, ValueError) as exc:
                raise RigFileError(f"{path}: {key} is {data[key]!r}; expected a number of px") from exc
        # What the calibration reports rides along, and `info` reads it: objects where the layout has them.
        for key in ("board", "mrcal"):
            if data.get(key) is not None and not isinstance(data[key], dict):
                raise RigFileError(f"{path}: {key} is a {type(data[key]).__name__}; expected an object or null")
        views = data.get("views") or []
        if not isinstance(views, list) or not all(isinstance(v, dict) for v in views):
            raise RigFileError(f"{path}: views is not a list of objects (one per board view)")
        return cls(tuple(int(v) for v in values["image_size"]), Camera(values["left.K"], values["left.dist"]),
                   Camera(values["right.K"], values["right.dist"]), values["R"], values["T"],
                   str(data.get("backend") or ""), reported["rms_px"], reported["epipolar_rms_px"],
                   data.get("board"), list(views), data.get("mrcal"))


def _plain(x: float):
    """A float for JSON: NaN (not reported) as null."""
    return None if x is None or not np.isfinite(x) else float(x)


def write_rig(path, rig: Rig) -> None:
    """Write the rig file, and first, when mrcal made the rig, mrcal's two .cameramodel files beside it (their
    names go in `mrcal.cameramodels`); every file atomically, so that a rig file never names a missing model."""
    path = Path(path)
    data = rig.as_json()
    if rig.cameramodels:
        data["mrcal"] = dict(data.get("mrcal") or {}, cameramodels={})
        for side, text in rig.cameramodels.items():
            model = cameramodel_path(path, side)
            with replacing(model) as tmp:
                tmp.write_text(text)
            data["mrcal"]["cameramodels"][side] = model.name
    with replacing(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def read_rig(path) -> Rig:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RigFileError(f"{path}: not a readable rig file ({exc})") from exc
    except RecursionError:  # json's parser recurses once per level of nesting
        raise RigFileError(f"{path}: not a readable rig file (JSON nested too deep to read)") from None
    return Rig.from_json(data, path)


def rig_sha256(rig: Rig) -> str:
    """A checksum of what a rig file calibrates (image size, cameras, their pose), however the JSON is laid out."""
    import hashlib

    h = hashlib.sha256()
    for value in (rig.image_size, rig.left.K, rig.left.dist, rig.right.K, rig.right.dist, rig.R, rig.T):
        h.update(np.ascontiguousarray(np.asarray(value, float), "<f8").tobytes())
    return h.hexdigest()


def _check_rig_geometry(values: dict, path) -> None:
    """What no calibrated rig can be: image sizes that are no sizes, camera matrices with no focal length or a
    principal point off the image, a rotation that is none, a baseline of zero or in metres."""
    w, h = (float(v) for v in values["image_size"])
    if not (w >= 16 and h >= 16 and w == int(w) and h == int(h)):
        raise RigFileError(f"{path}: image_size is {values['image_size'].tolist()}; expected width and height in px")
    for side in ("left", "right"):
        K = values[f"{side}.K"]
        if not (K[0, 0] > 0 and K[1, 1] > 0) or not np.allclose(K[2], [0, 0, 1]) or abs(K[1, 0]) > 1e-6 * K[1, 1]:
            raise RigFileError(f"{path}: {side}.K is {K.tolist()}; expected a camera matrix [[fx, s, cx], "
                                   f"[0, fy, cy], [0, 0, 1]] with focal lengths fx, fy > 0 px")
        if not (-w < K[0, 2] < 2 * w and -h < K[1, 2] < 2 * h):
            raise RigFileError(f"{path}: {side}.K's principal point ({K[0, 2]:g}, {K[1, 2]:g}) px is far off "
                                   f"the {w:g}x{h:g} px image")
    R = values["R"]
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-4) and np.linalg.det(R) > 0):
        raise RigFileError(f"{path}: R is {R.tolist()}; expected a rotation matrix (orthonormal, det +1)")
    baseline = float(np.linalg.norm(values["T"]))
    if baseline < 5.0:
        hint = " (in metres? the rig file is in mm)" if baseline > 0 else ""
        raise RigFileError(f"{path}: T is {values['T'].tolist()}, a baseline of {baseline:g} mm; a stereo rig's "
                               f"cameras are tens to hundreds of mm apart{hint}")
    if baseline > 5000.0:
        raise RigFileError(f"{path}: T is {values['T'].tolist()}, a baseline of {baseline:g} mm; expected mm, tens "
                               f"to hundreds of them")


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_rig(path):
    rig = read_rig(path)
    views = rig.views
    used = sum(1 for v in views if v.get("used"))
    summary = [f"{rig.image_size[0]} x {rig.image_size[1]} px, baseline {rig.baseline_mm:.1f} mm",
               f"RMS {rig.rms_px:.3f} px, epipolar RMS {rig.epipolar_rms_px:.3f} px, {used} of {len(views)} "
               f"views used"]
    provenance = {"backend": rig.backend, "board": json.dumps(rig.board, sort_keys=True)}
    left_out = [f"{v['name']} ({v.get('reason') or 'outlier'})" for v in views if not v.get("used")]
    if left_out:
        provenance["views_left_out"] = ", ".join(left_out)
    if rig.mrcal is not None:
        provenance["mrcal_cameramodels"] = json.dumps(rig.mrcal.get("cameramodels", {}), sort_keys=True)
    return summary, provenance


def read_cameramodel(path) -> dict:
    """An mrcal .cameramodel file (a Python literal: lensmodel, intrinsics, extrinsics, imagersize, ...), read
    without mrcal."""
    import ast

    path = Path(path)
    try:
        model = ast.literal_eval(path.read_text())
    except (OSError, ValueError, SyntaxError) as exc:
        raise RigFileError(f"{path}: not a readable mrcal camera model ({exc})") from exc
    if not isinstance(model, dict) or not {"lensmodel", "intrinsics", "imagersize"} <= set(model):
        raise RigFileError(f"{path}: not an mrcal camera model (no lensmodel, intrinsics and imagersize)")
    return model


def _describe_cameramodel(path):
    model = read_cameramodel(path)
    fx, fy, cx, cy = model["intrinsics"][:4]
    # RIG.SIDE.cameramodel beside RIG.json (cameramodel_path)
    rig, _, side = Path(path).name.removesuffix(".cameramodel").rpartition(".")
    provenance = {"camera": side} if rig else {}
    if rig and Path(path).with_name(f"{rig}.json").is_file():
        provenance["rig_file"] = f"{rig}.json"
    return [f"{model['lensmodel']}, {model['imagersize'][0]} x {model['imagersize'][1]} px, focal length "
            f"{fx:.1f} x {fy:.1f} px, principal point ({cx:.1f}, {cy:.1f}) px",
            "with mrcal's optimization inputs (its uncertainty can be evaluated)" if "optimization_inputs" in model
            else "without mrcal's optimization inputs"], provenance


from .format import Format  # noqa: E402 (the formats' declaration closes the module)

FORMATS = (Format(RIG_FORMAT, "rig", _describe_rig, recorded="json"),
           Format("mrcal-cameramodel", "mrcal camera model (beside the rig file)", _describe_cameramodel,
                  suffixes=(".cameramodel",)))
