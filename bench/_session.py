"""A one-actor phantom session (neutral and one smile take) for the measurement benches."""

import tempfile
from pathlib import Path

import h5py

from facemodes.capture import camera_effects, phantom
from facemodes.config import default
from facemodes.measure import calibrate
from facemodes.report import accuracy
from facemodes.io.images import read_grey, view_images
from facemodes.io.truth import truth_rig


def add_session_options(p) -> None:
    """The measurement benches' options for the session and its rig: --pixel-samples, --calibrated, --camera,
    --frames, --moved-subsets, --whole-subsets."""
    p.add_argument("--pixel-samples", type=int, default=phantom.PIXEL_SAMPLES,
                   help="real face: texture samples per pixel and axis (1: at the pixel's centre, as before)")
    p.add_argument("--calibrated", type=int, default=default("phantom.boards"), metavar="BOARDS",
                   help="calibrate the rig (OpenCV) from this many ChArUco views of the session, as the workflow's "
                        "calibrate rule does (default: the workflow's phantom.boards); 0: the true rig")
    p.add_argument("--camera", choices=["realistic"], default=None,
                   help="every image, the boards' too, as the realistic camera records it (camera_effects.REALISTIC)")
    p.add_argument("--frames", type=int, default=1,
                   help="every image, the boards' too, a burst of this many frames (phantom frames), averaged when read")
    p.add_argument("--moved-subsets", action="store_true",
                   help="points at the skin's edge matched with subsets moved onto it (reconstruct shift=True)")
    p.add_argument("--whole-subsets", action="store_true",
                   help="points at the skin's edge not matched with subsets truncated to it (reconstruct "
                        "truncate=False)")


def one_take(size, face_model="procedural"):
    """Images {neutral_left, neutral_right, take_left, take_right} (one smile take), the true rig, face_R, face_t."""
    images, rig, face_R, face_t, _ = session(size, ("smile",), face_model=face_model)
    images.update(take_left=images.pop("smile_left"), take_right=images.pop("smile_right"))
    return images, rig, face_R, face_t


def session(size, expressions, face_model="ict", seed=0, pixel_samples=phantom.PIXEL_SAMPLES, boards=0, camera=None,
            frames=1):
    """One actor's neutral and one take of each expression: images {neutral_left, ..., <expression>_left, ...}, the
    true rig, face_R, face_t, and the truth: {shape (accuracy.actor_truth), fields: {expression: points_left -> true
    displacement (mm)}}, on the real face also mesh (true neutral vertices in the left frame, faces) and
    displacement {expression: per vertex}. pixel_samples: the texture samples per pixel and axis
    (phantom.write_dataset). boards: when > 0, the rig is calibrated (OpenCV) from that many ChArUco views of the
    session, as the workflow's calibrate rule does, instead of the true one. camera: a preset of the configuration's
    phantom.camera ("realistic"), or camera_effects.CameraEffects, applied to every image, the boards' included, or None (clean images). frames: every
    image, the boards' included, a burst of that many frames (phantom.write_dataset), read as their mean."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        phantom.write_dataset(tmp, seed=seed, actors=1, takes=1, image_size=size, n_boards=boards or 3,
                              chessboard=False, expression_names=tuple(expressions), face_model=face_model,
                              pixel_samples=pixel_samples,
                              camera=camera if isinstance(camera, camera_effects.CameraEffects)
                              else camera_effects.from_config({"camera": camera}), frames=frames)
        actor = tmp / "actors" / "actor1"
        images = {}
        for view, name in [("neutral", "neutral")] + [(f"{e}/take1", e) for e in expressions]:
            images[f"{name}_left"], images[f"{name}_right"] = map(read_grey,
                                                                  view_images(actor / view))
        rig = truth_rig(tmp / "truth.h5")
        if boards:
            folder = tmp / "calibration"
            rig = calibrate.calibrate(folder, calibrate.read_board_json(folder / "board.json"), "opencv")
            print(f"rig calibrated from {boards} ChArUco views: RMS {rig.rms_px:.3f} px, epipolar RMS "
                  f"{rig.epipolar_rms_px:.3f} px")
        with h5py.File(tmp / "truth.h5") as f:
            face_R, face_t = f["rig/face_R"][()], f["rig/face_t"][()]
        # Keep what the truth needs in memory: the temporary folder goes.
        truth = {"shape": accuracy.actor_truth(tmp / "truth.h5", "actor1"),
                 "fields": {e: accuracy.true_displacement_field(tmp / "truth.h5", "actor1", e, "take1")
                            for e in expressions}}
        if face_model == "ict":
            with h5py.File(tmp / "truth.h5") as f:
                g = f["actors/actor1"]
                truth["mesh"] = g["neutral/vertices"][()], g["neutral/faces"][()]
                truth["displacement"] = {e: g[f"{e}/take1/displacement"][()] for e in expressions}
    return images, rig, face_R, face_t, truth
