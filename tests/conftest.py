"""Shared fixtures: one measured phantom session (640 x 512, true rig), reused by the measurement and repair tests
so that the expensive steps (rendering, reconstruction, tracking) run once per test session. It uses the procedural
face: those tests compare against its exactly known surface and expression fields (facemodes.capture.face, .expressions)."""

from dataclasses import dataclass
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from facemodes.capture import phantom
from facemodes.measure import reconstruct, track
from facemodes.io.neutral import neutral_mesh
from facemodes.io.rig import Rig
from facemodes.io.truth import truth_rig


@dataclass
class Measured:
    root: Path
    rig: Rig
    face_R: np.ndarray
    face_t: np.ndarray
    neutral_left: np.ndarray
    neutral_right: np.ndarray
    take_left: np.ndarray
    take_right: np.ndarray
    rec: reconstruct.Reconstruction  # step 4 px, subsets of 17 px
    take: track.Track  # smile/take1 tracked from rec


@pytest.fixture(scope="session")
def measured(tmp_path_factory):
    out = tmp_path_factory.mktemp("measured")
    phantom.write_dataset(out, seed=0, actors=1, takes=1, image_size=(640, 512), n_boards=3, chessboard=False,
                          expression_names=("smile",), face_model="procedural")
    read = lambda p: cv2.imread(str(out / "actors" / "actor1" / p), cv2.IMREAD_GRAYSCALE)
    rig = truth_rig(out / "truth.h5")
    with h5py.File(out / "truth.h5") as f:
        face_R, face_t = f["rig/face_R"][()], f["rig/face_t"][()]
    nl, nr = read("neutral/left.png"), read("neutral/right.png")
    tl, tr = read("smile/take1/left.png"), read("smile/take1/right.png")
    rec = reconstruct.reconstruct(rig, nl, nr, step=4, radius=8)
    neutral_mesh(rec)  # drops isolated points, as the neutral files do
    return Measured(out, rig, face_R, face_t, nl, nr, tl, tr, rec, track.track(rig, rec, nl, tl, tr, radius=8))
