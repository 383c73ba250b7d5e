"""A one-actor phantom session (neutral and one smile take) for the measurement benches."""

import tempfile
from pathlib import Path

import cv2
import h5py

from facemodes import phantom


def one_take(size):
    """Images {neutral_left, neutral_right, take_left, take_right}, the true rig, face_R, face_t."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        phantom.write_dataset(tmp, seed=0, actors=1, takes=1, image_size=size, n_boards=3, chessboard=False,
                              expression_names=("smile",))
        read = lambda q: cv2.imread(str(tmp / "actors" / "actor1" / q), cv2.IMREAD_GRAYSCALE)
        images = {"neutral_left": read("neutral/left.png"), "neutral_right": read("neutral/right.png"),
                  "take_left": read("smile/take1/left.png"), "take_right": read("smile/take1/right.png")}
        rig = phantom.truth_rig(tmp / "truth.h5")
        with h5py.File(tmp / "truth.h5") as f:
            face_R, face_t = f["rig/face_R"][()], f["rig/face_t"][()]
    return images, rig, face_R, face_t
