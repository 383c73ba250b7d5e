"""Sequence takes: left/ and right/ folders of numbered frames, tracked frame by frame against the neutral, each
frame started from the one before; the sequence take file; and the refusals (frames that do not pair, a frame
that cannot be read in the middle: what was measured before it kept)."""

import cv2
import numpy as np
import pytest

from facemodes.cli import main
from facemodes.io.rig import rig_sha256, write_rig
from facemodes.io.take import read_sequence_track
from facemodes.measure import reconstruct


@pytest.fixture()
def session(tmp_path, measured):
    """The measured phantom's rig and neutral as files, and a sequence of three frames: the neutral itself, then
    the smile take twice (the third frame starts from the second's matches, on the same images)."""
    write_rig(tmp_path / "rig.json", measured.rig)
    reconstruct.write_neutral(tmp_path / "neutral", measured.rec, measured.neutral_left,
                              {"rig_sha256": rig_sha256(measured.rig)})
    sequence = tmp_path / "smile_sequence"
    frames = [(measured.neutral_left, measured.neutral_right), (measured.take_left, measured.take_right),
              (measured.take_left, measured.take_right)]
    for side, k in (("left", 0), ("right", 1)):
        (sequence / side).mkdir(parents=True)
        for i, pair in enumerate(frames):
            cv2.imwrite(str(sequence / side / f"frame{i + 1:06d}.png"), pair[k])
    return tmp_path, sequence


def test_a_sequence_is_tracked_frame_by_frame_against_the_neutral(session, measured, capsys):
    tmp_path, sequence = session
    assert main(["track-sequence", str(tmp_path / "rig.json"), str(tmp_path / "neutral"), str(sequence),
                 "--fps", "25", "--out", str(tmp_path / "seq.h5")]) == 0
    seq = read_sequence_track(tmp_path / "seq.h5")
    rows = measured.rec.valid
    assert seq.displacement.shape == (3, int(rows.sum()), 3) and np.allclose(seq.time_s, [0.0, 0.04, 0.08])
    # The neutral as a frame: nothing moved (the matcher's noise floor only).
    still = np.linalg.norm(seq.displacement[0][seq.valid[0]], axis=1)
    assert seq.valid[0].mean() > 0.9 and np.sqrt(np.mean(still**2)) < 0.01, np.sqrt(np.mean(still**2))
    # The take as a frame, re-seeded from the neutral frame's matches or not, is what tracking the take gives.
    take_valid, take_displacement = measured.take.valid[rows], measured.take.displacement[rows]
    for f in (1, 2):
        both = seq.valid[f] & take_valid
        assert both.sum() > 0.95 * take_valid.sum()
        difference = np.linalg.norm(seq.displacement[f][both] - take_displacement[both], axis=1)
        assert np.sqrt(np.mean(difference**2)) < 0.005, (f, np.sqrt(np.mean(difference**2)))
    assert main(["info", str(tmp_path / "seq.h5")]) == 0
    said = capsys.readouterr().out
    assert "3 frames over 0.08 s" in said and "25.0 frames/s" in said


def test_frames_that_do_not_pair_are_refused_and_an_unreadable_frame_keeps_the_frames_before_it(session, capsys):
    tmp_path, sequence = session
    out = tmp_path / "seq.h5"
    (sequence / "right" / "frame000003.png").rename(sequence / "right" / "frame000004.png")
    args = ["track-sequence", str(tmp_path / "rig.json"), str(tmp_path / "neutral"), str(sequence), "--fps", "25",
            "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "frame 3 is in left/ but not in right/" in err and len(err.splitlines()) == 1 and not out.exists()
    (sequence / "right" / "frame000004.png").rename(sequence / "right" / "frame000003.png")
    (sequence / "left" / "frame000002.png").write_bytes(b"not a png")  # a frame broken in the middle
    assert main(args) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if "error" in line]
    assert len(err) == 1 and "frame 2 of 3" in err[0] and "frame000002.png" in err[0]
    assert f"the 1 frames before it are in {out}" in err[0]
    assert read_sequence_track(out).displacement.shape[0] == 1
    assert main(args[:-4] + ["--fps", "0", "--out", str(tmp_path / "zero.h5")]) == 2
    assert "must be positive" in capsys.readouterr().err and not (tmp_path / "zero.h5").exists()
