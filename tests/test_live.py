"""facemodes live: a stereo stream (two video files played at their rate) read frame by frame against the actor's
neutral, coded in its modes, recognised with its statistics, published on a Lab Streaming Layer outlet that a
pylsl inlet on this machine receives, and as JSON lines; and the refusals (videos that do not pair, a source that
does not open, a frame that cannot be decoded in the middle)."""

import json
import os
import threading

import numpy as np
import pytest

from facemodes.cli import main
from facemodes.io.rig import rig_sha256, write_rig
from facemodes.io.statistics import ExpressionStatistics, write_statistics
from facemodes.io.video import write_video
from facemodes.live.outlets import channel_labels
from facemodes.measure import reconstruct

pylsl = pytest.importorskip("pylsl")

N_MODES = 10


@pytest.fixture(scope="module")
def actor(tmp_path_factory, measured):
    """The measured phantom's rig, neutral, FE surface and modes as files, and a stereo video of four frames: the
    neutral, the smile take twice, the neutral again (lossless)."""
    tmp = tmp_path_factory.mktemp("live")
    write_rig(tmp / "rig.json", measured.rig)
    reconstruct.write_neutral(tmp / "neutral", measured.rec, measured.neutral_left,
                              {"rig_sha256": rig_sha256(measured.rig)})
    assert main(["repair", str(tmp / "neutral" / "neutral.ply"), "--nodes", "600",
                 "--out", str(tmp / "face.ply")]) == 0
    assert main(["modes", str(tmp / "face.ply"), "--n-modes", str(N_MODES), "--out", str(tmp / "modes.h5")]) == 0
    m = measured
    for side, frames in (("left", [m.neutral_left, m.take_left, m.take_left, m.neutral_left]),
                         ("right", [m.neutral_right, m.take_right, m.take_right, m.neutral_right])):
        write_video(tmp / f"{side}.mkv", frames, 25.0)
    return tmp


def live(tmp, *extra, left="left.mkv", right="right.mkv"):
    return ["live", str(tmp / "rig.json"), str(tmp / "neutral"), str(tmp / "modes.h5"), "--left-video",
            str(tmp / left), "--right-video", str(tmp / right), *extra]


def json_lines(text):
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def test_a_stereo_video_is_read_live_coded_recognised_and_received_by_an_lsl_inlet(actor, capsys):
    # Coordinates alone first: the neutral frames code as (almost) nothing, the take's frames as one expression.
    assert main(live(actor, "--no-lsl", "--points", "800", "--as-fast")) == 0
    out, err = capsys.readouterr()
    rows = json_lines(out)
    assert [r["frame"] for r in rows] == [1, 2, 3, 4] and [r["time_s"] for r in rows] == [0.0, 0.04, 0.08, 0.12]
    c = np.array([r["coordinates"] for r in rows])
    assert c.shape == (4, N_MODES) and all(r["expression"] is None and r["confidence"] is None for r in rows)
    # The grid thinned to 800 points at most (its rows and columns at a stride of about 3): the FE nodes about its
    # edge and its holes, which the full grid measures, go unmeasured.
    assert 400 < rows[0]["tracked_points"] <= 800 and rows[1]["measured_share"] > 0.55
    assert np.linalg.norm(c[0]) < 0.05 * np.linalg.norm(c[1]) and np.linalg.norm(c[3]) < 0.05 * np.linalg.norm(c[1])
    assert np.linalg.norm(c[2] - c[1]) < 0.02 * np.linalg.norm(c[1])
    assert "4 of 4 frames read and published" in err and "0 dropped" in err
    assert "latency from frame read to publication" in err
    # At the video's own rate (25 frames/s, faster than frames are read here), a frame the reader cannot keep up
    # with is dropped and counted, never queued: the last frame is always read.
    assert main(live(actor, "--no-lsl", "--points", "800")) == 0
    out, err = capsys.readouterr()
    paced = json_lines(out)
    assert paced[0]["frame"] == 1 and paced[-1]["frame"] == 4
    assert f"{len(paced)} of 4 frames read and published" in err and f"; {4 - len(paced)} dropped" in err
    # With statistics (a smile whose mean is the take's, a frown far from it), on an LSL stream an inlet receives.
    stats = ExpressionStatistics(["smile", "frown"], np.array([3, 3]), np.vstack([c[1], -3 * c[1]]),
                                 np.full((2, N_MODES), 0.05 * np.abs(c[1]).max()), np.zeros(2))
    write_statistics(actor / "statistics.h5", actor / "statistics.csv", stats)
    name = f"facemodes-test-{os.getpid()}"
    received = {}

    def receive():
        found = pylsl.resolve_byprop("name", name, timeout=30)
        if not found:
            return
        inlet = pylsl.StreamInlet(found[0])
        info = inlet.info(timeout=10)
        received["info"] = info
        samples, stamps = [], []
        while len(samples) < 4:
            chunk, times = inlet.pull_chunk(timeout=30)
            if not chunk:
                break
            samples += chunk
            stamps += times
        received["samples"], received["stamps"] = np.array(samples), np.array(stamps)

    thread = threading.Thread(target=receive)
    thread.start()
    assert main(live(actor, "--statistics", str(actor / "statistics.h5"), "--lsl", name, "--wait", "30",
                     "--points", "800", "--as-fast")) == 0
    thread.join(60)
    out, err = capsys.readouterr()
    rows = json_lines(out)
    assert "an inlet connected" in err
    assert [r["expression"] for r in rows] == ["neutral", "smile", "smile", "neutral"]
    assert all(0.5 < r["confidence"] <= 1.0 for r in rows)
    # The stream's layout: its channels by label, and the expressions by index.
    info = received["info"]
    labels = channel_labels(N_MODES)
    assert (info.channel_count(), info.type(), info.channel_format()) == (len(labels), "facemodes", pylsl.cf_float32)
    channel, found = info.desc().child("channels").child("channel"), []
    while not channel.empty():
        found.append(channel.child_value("label"))
        channel = channel.next_sibling()
    assert found == labels
    entry, names = info.desc().child("expressions").child("expression"), {}
    while not entry.empty():
        names[int(entry.child_value("index"))] = entry.child_value("name")
        entry = entry.next_sibling()
    assert names == {0: "smile", 1: "frown", 2: "neutral"}
    # Its content: what the JSON lines said, frame by frame (float32), stamped in order.
    samples = received["samples"]
    assert samples.shape == (4, len(labels)) and np.all(np.diff(received["stamps"]) > 0)
    for r, sample in zip(rows, samples):
        assert np.allclose(sample[:N_MODES], r["coordinates"], rtol=1e-6, atol=1e-6 * np.abs(c).max())
        assert names[int(sample[N_MODES])] == r["expression"]
        assert sample[N_MODES + 1] == pytest.approx(r["confidence"], rel=1e-6)
        assert (sample[N_MODES + 2], sample[N_MODES + 3]) == pytest.approx((r["tracked_points"], r["measured_share"]),
                                                                             rel=1e-6)


def test_videos_that_do_not_pair_a_source_that_does_not_open_and_a_broken_frame_are_refused(actor, measured,
                                                                                             capsys):
    m = measured
    write_video(actor / "short.mkv", [m.neutral_right, m.take_right], 25.0)
    assert main(live(actor, "--no-lsl", right="short.mkv")) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("4 frames against 2 frames; a stereo pair's videos must match"), err
    assert len(err.splitlines()) == 1 and "short.mkv" in err
    write_video(actor / "slow.mkv", [m.neutral_right] * 4, 10.0)
    assert main(live(actor, "--no-lsl", right="slow.mkv")) == 2
    assert "25 frames/s against 10 frames/s" in capsys.readouterr().err
    assert main(["live", str(actor / "rig.json"), str(actor / "neutral"), str(actor / "modes.h5"), "--left", "97",
                 "--right", "98", "--no-lsl"]) == 2
    err = capsys.readouterr().err
    assert "97: does not open (not a camera, or no camera at that index)" in err and len(err.strip().splitlines()) == 1
    # A file cut in the middle: the frames before the cut are read and published, then one line says where it broke.
    data = (actor / "left.mkv").read_bytes()
    (actor / "cut.mkv").write_bytes(data[: len(data) * 5 // 8])
    code = main(live(actor, "--no-lsl", "--points", "800", "--as-fast", left="cut.mkv"))
    out, err = capsys.readouterr()
    published = len(json_lines(out))
    assert code == 2 and 1 <= published < 4, (code, published, err)
    last = err.strip().splitlines()[-1]
    assert f"cannot be decoded; {published} frames were read and published before it" in last, last


def test_a_frames_start_is_predicted_at_constant_velocity_and_no_farther_than_icgn_converges_from():
    from facemodes.live.reading import PREDICTED_PX, predicted
    from facemodes.measure.correlation import Match
    from facemodes.measure.track import Matches

    def matches(parameters, tracked):
        n = len(parameters)
        m = Match(np.zeros((n, 2)), np.tile(np.eye(3), (n, 1, 1)), np.zeros(n), np.ones(n, int), np.ones(n, bool),
                  np.array(parameters, float), np.zeros((n, 2)))
        return Matches(m, m, np.array(tracked))

    # Quadratic coefficients: u terms then v terms. Point 0 moves 0.5 px in x a frame, point 1 jumped 6 px (a
    # face that moved and stops: capped), point 2 was not tracked in the first frame (kept where it is).
    zero = np.zeros(12)
    first = matches([zero, zero, zero], [True, True, False])
    second = matches([[0.5, 0.01, 0, 0, 0, 0, 0.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 6.0, 0, 0, 0, 0, 0],
                      [1.0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0]], [True, True, True])
    guess = predicted(0.0, first, 0.04, second, 0.08).temporal.parameters
    assert np.allclose(guess[0], 2 * second.temporal.parameters[0])  # on at the same velocity, the slope too
    assert np.isclose(guess[1, 6], 6.0 + PREDICTED_PX) and np.allclose(guess[1, :6], 0)
    assert np.array_equal(guess[2], second.temporal.parameters[2])
    # Three frames' gap after one: twice the step at most; times that do not increase: no prediction.
    assert np.isclose(predicted(0.0, first, 0.04, second, 0.2).temporal.parameters[0, 0], 0.5 + 2 * 0.5)
    assert predicted(0.04, first, 0.04, second, 0.08) is None


def test_the_grid_is_thinned_to_about_the_points_asked_for_at_a_fractional_stride(measured):
    """live.reading.thinned: the most points up to the number asked for, not only a quarter or a ninth of the
    grid: its rows and columns at a stride in steps of 0.05, unevenly spaced, and its lines say where they are."""
    from facemodes.live.reading import thinned

    neutral = measured.rec
    total = int(neutral.valid.sum())
    counts = []
    for asked in (total // 3, total // 2, total - 1):
        grid, stride, (rows, cols) = thinned(neutral, asked)
        counts.append(int(grid.valid.sum()))
        assert 0.85 * asked < counts[-1] <= asked, (asked, counts[-1], stride)
        assert grid.grid_shape == (len(rows), len(cols)) and 1 < stride < 2
        assert np.all(np.diff(rows) >= 1) and np.all(np.diff(rows) <= 2) and rows[0] == 0
        idx = (rows[:, None] * neutral.grid_shape[1] + cols[None, :]).ravel()
        assert np.array_equal(grid.points, neutral.points[idx], equal_nan=True)
    assert counts[0] < counts[1] < counts[2]
    grid, stride, _ = thinned(neutral, total)
    assert stride == 1.0 and int(grid.valid.sum()) == total


def test_a_window_of_the_rectified_image_is_the_whole_rectification_there(measured):
    """stereo.rectify_window (the live reader's frames): the rectified pixels of a window, from the part of the
    image they read, are rectify()'s there, to 1e-4 of a grey level, in the middle and at the image's border."""
    from facemodes.measure import compiled
    from facemodes.measure.stereo import rectification, rectify, rectify_window

    rect = rectification(measured.rig)
    for side, image in (("left", measured.take_left), ("right", measured.take_right)):
        whole = rectify(rect, image, side)
        h, w = whole.shape
        for rows, cols in ((slice(100, 300), slice(150, 420)), (slice(0, 120), slice(w - 90, w))):
            part = rectify_window(rect, image, side, rows, cols)
            assert part.shape == whole[rows, cols].shape
            assert np.abs(part - whole[rows, cols]).max() < 1e-4
            if compiled.available():
                fast = rectify_window(rect, image, side, rows, cols, compiled.remap)
                assert np.abs(fast - whole[rows, cols]).max() < 1e-4


def test_the_reading_keeps_numpys_and_opencvs_thread_pools_to_one_thread_and_gives_them_back():
    """live.session.single_threaded_pools: while frames are read, OpenCV's pool and numpy's BLAS run on one thread
    (numba's kernels have the cores); afterwards, and after an error, both are as they were."""
    import cv2
    threadpool_info = pytest.importorskip("threadpoolctl").threadpool_info

    from facemodes.live.session import single_threaded_pools

    blas = lambda: [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    cv2.setNumThreads(2)
    before = blas()
    assert before, "numpy's BLAS is not seen by threadpoolctl"
    with single_threaded_pools():
        assert cv2.getNumThreads() == 1 and all(n == 1 for n in blas())
    assert cv2.getNumThreads() == 2 and blas() == before
    with pytest.raises(RuntimeError):
        with single_threaded_pools():
            raise RuntimeError("a frame failed")
    assert cv2.getNumThreads() == 2 and blas() == before
