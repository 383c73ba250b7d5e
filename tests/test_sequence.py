"""Sequence takes: left/ and right/ folders of numbered frames, tracked frame by frame against the neutral, each
frame started from the one before; the sequence take file; and the refusals (frames that do not pair, a frame
that cannot be read in the middle: what was measured before it kept)."""

import cv2
import numpy as np
import pytest

from facemodes.cli import main
from facemodes.io.csv import read_table
from facemodes.io.displacements import Displacements, read_displacements, write_displacements
from facemodes.io.rig import rig_sha256, write_rig
from facemodes.io.statistics import ExpressionStatistics, write_statistics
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
    # On the FE surface, one take per frame, and their coordinates as a time series.
    assert main(["repair", str(tmp_path / "neutral" / "neutral.ply"), "--nodes", "800",
                 "--out", str(tmp_path / "face.ply")]) == 0
    assert main(["transfer", str(tmp_path / "face.ply"), str(tmp_path / "neutral" / "neutral.ply"),
                 str(tmp_path / "seq.h5"), "--name", "smile/take1", "--out", str(tmp_path / "d.h5")]) == 0
    d = read_displacements(tmp_path / "d.h5")
    assert d.takes == [f"smile/take1#{i:06d}" for i in (1, 2, 3)] and d.expressions == ["smile"] * 3
    assert main(["modes", str(tmp_path / "face.ply"), "--n-modes", "12", "--out", str(tmp_path / "modes.h5")]) == 0
    assert main(["project", str(tmp_path / "modes.h5"), str(tmp_path / "d.h5"), "--out", str(tmp_path / "x.h5"),
                 "--series", str(tmp_path / "series.csv")]) == 0
    rows = read_table(tmp_path / "series.csv")
    assert rows[0] == ["take", "frame", "time_s", "mode", "coordinate"] and len(rows) == 1 + 3 * 12
    c = np.array([float(r[4]) for r in rows[1:]]).reshape(3, 12)
    assert {r[0] for r in rows[1:]} == {"smile/take1"} and [float(rows[1 + 12 * f][2]) for f in range(3)] == [
        0.0, 0.04, 0.08]
    # The neutral frame codes as (almost) nothing, the two take frames as the same expression.
    assert np.linalg.norm(c[0]) < 0.05 * np.linalg.norm(c[1])
    assert np.linalg.norm(c[2] - c[1]) < 0.02 * np.linalg.norm(c[1])
    capsys.readouterr()
    assert main(["info", str(tmp_path / "series.csv")]) == 0
    assert "1 sequence take (smile/take1), 3 frames over 0.08 s, 12 coordinates" in capsys.readouterr().out
    # The figure, and each frame read among the actor's expressions and the neutral: a statistics file whose smile
    # is the take's (its mean the second frame's coordinates) and a frown far from it.
    stats = ExpressionStatistics(["smile", "frown"], np.array([3, 3]), np.vstack([c[1], -3 * c[1]]),
                                 np.full((2, 12), 0.05 * np.abs(c[1]).max()), np.zeros(2))
    write_statistics(tmp_path / "statistics.h5", tmp_path / "statistics.csv", stats)
    assert main(["plot-series", str(tmp_path / "series.csv"), "--statistics", str(tmp_path / "statistics.h5"),
                 "--out", str(tmp_path / "series.png")]) == 0
    said = capsys.readouterr().err
    assert "read as neutral from 0.00 s, smile from 0.04 s" in said and (tmp_path / "series.png").stat().st_size > 0
    # A still take's displacements have no frame times: no series, and nothing written.
    still = read_displacements(tmp_path / "d.h5")
    write_displacements(tmp_path / "still.h5", Displacements(still.displacement[1:2], still.valid[1:2],
                                                             ["smile/take1"], {}))
    assert main(["project", str(tmp_path / "modes.h5"), str(tmp_path / "still.h5"), "--out",
                 str(tmp_path / "y.h5"), "--series", str(tmp_path / "s2.csv")]) == 2
    assert "not one sequence take's frames" in capsys.readouterr().err
    assert not (tmp_path / "y.h5").exists() and not (tmp_path / "s2.csv").exists()


@pytest.mark.slow  # about 30 s: two sequences tracked
def test_a_sequence_as_two_videos_is_tracked_at_the_containers_rate_and_a_rate_that_disagrees_is_refused(
        session, measured, capsys):
    from facemodes.io.video import write_video

    tmp_path, frames = session
    videos = tmp_path / "smile_videos"
    videos.mkdir()
    m = measured
    for side, pair in (("left", [m.neutral_left, m.take_left]), ("right", [m.neutral_right, m.take_right])):
        write_video(videos / f"{side}.mkv", pair, 10.0)
    args = ["track-sequence", str(tmp_path / "rig.json"), str(tmp_path / "neutral"), str(videos)]
    assert main(args + ["--out", str(tmp_path / "v.h5")]) == 0
    from_videos = read_sequence_track(tmp_path / "v.h5")
    assert np.allclose(from_videos.time_s, [0.0, 0.1])
    # The same images as frames: the same displacements.
    assert main(["track-sequence", str(tmp_path / "rig.json"), str(tmp_path / "neutral"), str(frames), "--fps",
                 "10", "--out", str(tmp_path / "f.h5")]) == 0
    from_frames = read_sequence_track(tmp_path / "f.h5")
    assert np.array_equal(from_videos.valid, from_frames.valid[:2])
    assert np.array_equal(from_videos.displacement, from_frames.displacement[:2])
    capsys.readouterr()
    assert main(args + ["--fps", "25", "--out", str(tmp_path / "w.h5")]) == 2
    err = capsys.readouterr().err
    assert "10 frames/s in the container, but 25 frames/s given" in err and not (tmp_path / "w.h5").exists()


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


def test_the_phantom_writes_a_sequence_take_from_neutral_through_the_apex_and_back_with_truth_per_frame(tmp_path):
    from facemodes.capture import phantom
    from facemodes.io.images import sequence_frames
    from facemodes.io.truth import read_session, read_take

    phantom.write_dataset(tmp_path / "s", seed=0, actors=1, takes=1, image_size=(640, 512), n_boards=3,
                          chessboard=False, expression_names=("smile",), face_model="ict", head_motion_deg=2.0,
                          frames_per_take=5, fps=30.0)
    take = tmp_path / "s" / "actors" / "actor1" / "smile" / "take1"
    assert [(a.name, b.name) for a, b in sequence_frames(take)] == [(f"frame{i:06d}.png",) * 2 for i in range(1, 6)]
    assert read_session(tmp_path / "s" / "truth.h5")["fps"] == 30.0
    frames = [read_take(tmp_path / "s" / "truth.h5", "actor1", "smile", f"take1/frame{i:06d}") for i in range(1, 6)]
    size = [np.linalg.norm(f["displacement"], axis=1).max() for f in frames]
    weights = [f["expression_weights"] for f in frames]
    # Neutral, onset, apex (the middle frame), release, neutral: the weights and the head motion with them.
    assert size[0] < 1e-9 and size[4] < 1e-9 and size[2] > 5.0 and 0.3 * size[2] < size[1] < 0.7 * size[2]
    assert np.allclose(weights[1], 0.5 * weights[2]) and np.allclose(weights[1], weights[3])
    assert np.allclose(frames[0]["head_R"], np.eye(3)) and not np.allclose(frames[2]["head_R"], np.eye(3))
    with pytest.raises(ValueError, match="frames_per_take"):
        phantom.write_dataset(tmp_path / "p", actors=1, face_model="procedural", frames_per_take=5)
    with pytest.raises(ValueError, match="frames_per_take"):
        phantom.write_dataset(tmp_path / "p", actors=1, frames_per_take=1)


@pytest.mark.slow  # two phantom sessions rendered
def test_the_phantom_writes_a_sequence_as_two_lossless_videos_holding_the_same_frames(tmp_path):
    from facemodes.capture import phantom
    from facemodes.io.images import sequence_frames

    options = dict(seed=0, actors=1, takes=1, image_size=(640, 512), n_boards=3, chessboard=False,
                   expression_names=("smile",), face_model="ict", head_motion_deg=2.0, frames_per_take=5, fps=30.0)
    phantom.write_dataset(tmp_path / "s", **options)
    take = tmp_path / "s" / "actors" / "actor1" / "smile" / "take1"
    # The same session with each side's frames as one lossless video: the same frames, every grey level.
    from facemodes.io.video import StereoVideo

    phantom.write_dataset(tmp_path / "v", **options, sequence_video="lossless")
    video_take = tmp_path / "v" / "actors" / "actor1" / "smile" / "take1"
    assert sorted(p.name for p in video_take.iterdir()) == ["left.mkv", "right.mkv"]
    with StereoVideo(video_take / "left.mkv", video_take / "right.mkv") as video:
        assert (video.frames, video.fps, video.size) == (5, 30.0, (640, 512))
        for (left, right), (lp, rp) in zip(video, sequence_frames(take)):
            assert np.array_equal(left, cv2.imread(str(lp), cv2.IMREAD_GRAYSCALE))
            assert np.array_equal(right, cv2.imread(str(rp), cv2.IMREAD_GRAYSCALE))
