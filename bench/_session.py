"""A one-actor phantom session (neutral and one smile take) for the measurement benches."""

import tempfile
from pathlib import Path

import cv2
import h5py

from facemodes import phantom


def one_take(size, face_model="procedural"):
    """Images {neutral_left, neutral_right, take_left, take_right} (one smile take), the true rig, face_R, face_t."""
    images, rig, face_R, face_t, _ = session(size, ("smile",), face_model=face_model)
    images.update(take_left=images.pop("smile_left"), take_right=images.pop("smile_right"))
    return images, rig, face_R, face_t


def session(size, expressions, face_model="ict", seed=0):
    """One actor's neutral and one take of each expression: images {neutral_left, ..., <expression>_left, ...}, the
    true rig, face_R, face_t, and a function (expression, points_left) -> the true displacement there (mm)."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        phantom.write_dataset(tmp, seed=seed, actors=1, takes=1, image_size=size, n_boards=3, chessboard=False,
                              expression_names=tuple(expressions), face_model=face_model)
        read = lambda q: cv2.imread(str(tmp / "actors" / "actor1" / q), cv2.IMREAD_GRAYSCALE)
        images = {"neutral_left": read("neutral/left.png"), "neutral_right": read("neutral/right.png")}
        for e in expressions:
            images[f"{e}_left"], images[f"{e}_right"] = read(f"{e}/take1/left.png"), read(f"{e}/take1/right.png")
        rig = phantom.truth_rig(tmp / "truth.h5")
        with h5py.File(tmp / "truth.h5") as f:
            face_R, face_t = f["rig/face_R"][()], f["rig/face_t"][()]
        shape = phantom.actor_truth(tmp / "truth.h5", "actor1")
        # Keep what the truth needs in memory: the temporary folder goes.
        fields = {e: phantom.true_displacement_field(tmp / "truth.h5", "actor1", e, "take1") for e in expressions}
    return images, rig, face_R, face_t, (shape, fields)
