"""The Snakemake workflow: a small real run, and what reruns when something changes (lint and formatting:
test_lint.py)."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from facemodes.io.modes import read_modes
from facemodes.io.coordinates import read_coordinates, read_coordinates_csv
from facemodes.io.semantic import read_semantic
from facemodes.io.avatar import read_avatar_ply
from facemodes.io.rig import read_rig

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SNAKEMAKE = str(BIN / "snakemake")

# Every test here reads the workflow_copy fixture's whole run of the workflow: all are slow, so that the default
# suite stays short; CI runs them (make test-slow).
pytestmark = pytest.mark.slow


def snakemake(workdir, *args, check=True):
    cmd = [SNAKEMAKE, "-s", str(workdir / "Snakefile"), "--directory", str(workdir), "--cores", "2", *args]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if check and run.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}")
    return run


def planned_jobs(workdir, *args):
    """The rules a dry run would run, with their counts."""
    out = snakemake(workdir, "--dry-run", "--quiet", "rules", *args).stdout
    jobs = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit() and parts[0] not in ("total", "job"):
            jobs[parts[0]] = int(parts[1])
    return jobs


# The embedded phantom, small: two actors, two expressions of two takes, 480 x 384 px, 400-node FE surfaces.
SMALL = """face: {actors: [ann, bob]}
phantom: {takes: 2, image_size: [480, 384], boards: 8, expressions: [smile, sad]}
repair: {target_nodes: 400}
modes: {n_modes: 8}
thickness: {up: [0, -1, 0], front: [0, 0, -1]}
"""


@pytest.fixture(scope="module")
def workflow_copy(tmp_path_factory):
    """The workflow with its own copy of the package sources (the code inputs), run once on a small config."""
    work = tmp_path_factory.mktemp("workflow")
    for item in ("Snakefile", "workflow", "scripts", "envs", "profiles", "config", "src"):
        src = ROOT / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, work / item)
    (work / "config" / "config.yaml").write_text(SMALL)
    run = snakemake(work)
    (work / "console.txt").write_text(run.stdout + run.stderr)  # what the user's terminal showed
    return work


def test_the_run_makes_every_actors_modes_and_figures(workflow_copy):
    for actor in ("ann", "bob"):
        basis = read_modes(workflow_copy / "results" / actor / "modes.h5")
        assert basis.n_modes == 8 and abs(len(basis.vertices) / 400 - 1) < 0.05
        assert (workflow_copy / "results" / actor / "neutral" / "colmap" / "sparse" / "cameras.bin").exists()
        accuracy = (workflow_copy / "results" / actor / "accuracy.csv").read_text().splitlines()
        assert accuracy[0] == "quantity,where,n,rms_mm,max_mm" and len(accuracy) == 1 + 3 + 4
        assert (workflow_copy / "results" / actor / "figures" / "mode_shapes.png").stat().st_size > 10000
        assert "*FREQUENCY" in (workflow_copy / "results" / actor / "calculix" / f"{actor}.inp").read_text()
        assert (workflow_copy / "benchmarks" / "modes" / f"{actor}.tsv").exists()
        table = (workflow_copy / "results" / actor / "statistics.csv").read_text().splitlines()
        assert table[0] == "expression,n_takes,reliability,mode,frequency_hz,mean,std"
        assert len(table) == 1 + 2 * 8  # two expressions, eight modes
        assert "accuracy" in (workflow_copy / "results" / actor / "recognition.csv").read_text()
        for name in ("smile", "sad"):
            assert (workflow_copy / "results" / actor / "avatar" / f"{name}.obj").exists()
            assert (workflow_copy / "results" / actor / "avatar" / f"{name}.gif").exists()
    # Every output carries its provenance: the configuration's checksum and the versions that made it.
    import h5py

    for rel in ("ann/neutral/neutral.h5", "ann/takes/smile/take1/track.h5", "ann/takes/smile/take1/displacement.h5",
                "ann/displacements.h5", "ann/coordinates.h5", "ann/statistics.h5", "ann/modes.h5"):
        with h5py.File(workflow_copy / "results" / rel) as f:
            assert len(f.attrs["config_sha256"]) == 64 and f.attrs["version_facemodes"], rel
            assert "version_numpy" in f.attrs, rel
    # The two actors have different faces, hence different modes.
    a = read_modes(workflow_copy / "results" / "ann" / "modes.h5")
    b = read_modes(workflow_copy / "results" / "bob" / "modes.h5")
    assert abs(a.frequency_hz[0] / b.frequency_hz[0] - 1) > 1e-3
    assert planned_jobs(workflow_copy) == {}  # nothing left to do
    rig = read_rig(workflow_copy / "results" / "rig.json")
    assert rig.rms_px < 0.5 and all(v["used"] for v in rig.views)


def test_the_per_take_table_beside_the_coordinates_file_holds_the_same_numbers(workflow_copy):

    for actor in ("ann", "bob"):
        p, takes = read_coordinates(workflow_copy / "results" / actor / "coordinates.h5")
        back, back_takes = read_coordinates_csv(workflow_copy / "results" / actor / "coordinates.csv")
        assert back_takes == takes == [f"{e}/take{t}" for e in ("smile", "sad") for t in (1, 2)]
        for name in ("coordinates", "residual", "valid_fraction", "condition"):
            assert np.array_equal(getattr(back, name), getattr(p, name)), (actor, name)
        assert p.coordinates.shape == (4, 8) and 0.5 < p.valid_fraction.min() <= p.valid_fraction.max() <= 1


def test_info_describes_every_file_the_workflow_writes(workflow_copy, capsys):
    from facemodes.cli import main

    r = workflow_copy / "results"
    kinds = {r / "rig.json": "rig (facemodes-rig, version 1)",
             r / "ann/neutral/neutral.h5": "measured neutral (facemodes-neutral, version 1)",
             r / "ann/neutral": "measured neutral (facemodes-neutral, version 1)",
             r / "ann/neutral/colmap": "COLMAP workspace (facemodes-colmap-workspace, version 1)",
             r / "ann/takes/smile/take1/track.h5": "take (tracked) (facemodes-take, version 1)",
             r / "ann/takes/smile/take1/displacement.h5": "displacements (facemodes-displacements, version 1)",
             r / "ann/displacements.h5": "displacements (facemodes-displacements, version 1)",
             r / "ann/modes.h5": "modal basis (facemodes-modes, version 2)",
             r / "ann/coordinates.h5": "coordinates (facemodes-coordinates, version 1)",
             r / "ann/statistics.h5": "expression statistics (facemodes-statistics, version 1)",
             r / "ann/semantic.h5": "semantic basis (facemodes-semantic, version 2)",
             workflow_copy / "resources/phantom/truth.h5": "phantom ground truth (facemodes-phantom-truth, version 1)",
             r / "ann/coordinates.csv": "coordinates table (one row per take)",
             r / "ann/statistics.csv": "expression statistics table",
             r / "ann/accuracy.csv": "accuracy against the phantom's truth",
             r / "ann/recognition.csv": "recognition (confusion matrix)",
             r / "ann/face.ply": "FE surface (facemodes repair)",
             r / "ann/modes.vtu": "modal basis for ParaView",
             ROOT / "config" / "takes.tsv": "sample sheet",
             r / "ann/registration.h5": "correspondence (template registered onto an actor) "
                                        "(facemodes-correspondence, version 1)",
             r / "ann/on_template.h5": "displacements (facemodes-displacements, version 1)",
             r / "population/face.ply": "FE surface (facemodes repair)",
             r / "population/coordinates.csv": "coordinates table (one row per take)",
             r / "population/recognition.csv": "leave-one-actor-out recognition (confusion matrix)",
             r / "population/spread.csv": "between- and within-actor spread per expression"}
    for path, kind in kinds.items():
        capsys.readouterr()
        assert main(["info", str(path)]) == 0, path
        out = capsys.readouterr().out
        assert out.startswith(f"{path}: {kind}"), out
        if path.suffix == ".h5" and "truth" not in path.name or path.name == "neutral":
            # what made it: the configuration's checksum and the versions
            assert "config_sha256: " in out and "version_facemodes: " in out, out
    capsys.readouterr()
    assert main(["info", str(r / "rig.json")]) == 0
    assert "backend: opencv" in capsys.readouterr().out


def test_the_console_shows_progress_and_no_lines_that_belong_in_a_rules_log(workflow_copy):
    console = (workflow_copy / "console.txt").read_text()
    assert "steps (100%) done" in console
    assert "Shell command: None" not in console
    # The libraries write to the process' stderr: their lines go to the rule's log, except COLMAP's information
    # lines (pycolmap's glog), which the workspace writer drops.
    log = (workflow_copy / "logs" / "reconstruct" / "ann.log").read_text()
    assert "fused.ply" in log and not re.search(r"^I\d{8} ", log, re.M)
    library_lines = [line for line in console.splitlines() if re.match(r"[IWE]\d{8} ", line)]
    assert not library_lines, library_lines[:5]


def test_changing_the_thickness_reruns_only_the_modal_bases_and_what_reads_them(workflow_copy):
    changed = workflow_copy / "thicker.yaml"
    changed.write_text("thickness: {upper_mm: 2.0}\n")
    jobs = planned_jobs(workflow_copy, "--configfile", str(changed))
    # Each actor's and the population's (no CalculiX deck for the population: not a face that was measured).
    assert jobs == {"modes": 3, "plot_modes": 3, "calculix_deck": 2, "project": 8, "gather_coordinates": 2,
                    "statistics": 3, "recognition": 2, "synthesis": 2, "population_coordinates": 1,
                    "population_recognition": 1, "all": 1}  # not the measurement, repair, transfer or registration


def test_fitting_the_model_adds_a_fit_per_actor_before_its_modes(workflow_copy):
    fit = workflow_copy / "fit.yaml"
    fit.write_text("modes: {fit: true}\n")
    jobs = planned_jobs(workflow_copy, "--configfile", str(fit))
    assert jobs["fit_model"] == 3 and jobs["modes"] == 3 and jobs["calculix_deck"] == 2  # and the population's
    assert not {"repair", "transfer", "track", "reconstruct"} & set(jobs)  # the takes are already measured


def test_an_actor_who_gave_one_expression_gets_statistics_but_no_recognition(workflow_copy):
    one = workflow_copy / "one.yaml"
    one.write_text("phantom: {expressions: [smile]}\n")
    jobs = planned_jobs(workflow_copy, "--configfile", str(one))
    assert jobs["statistics"] == 3 and jobs["synthesis"] == 2 and "recognition" not in jobs
    assert "population_recognition" not in jobs


def test_softening_the_model_makes_each_actors_modes_read_its_takes(workflow_copy):
    soft = workflow_copy / "soft.yaml"
    soft.write_text("modes: {softening: 0.98}\n")
    jobs = planned_jobs(workflow_copy, "--configfile", str(soft))
    assert jobs == {"modes": 3, "plot_modes": 3, "calculix_deck": 2, "project": 8, "gather_coordinates": 2,
                    "statistics": 3, "recognition": 2, "synthesis": 2, "population_coordinates": 1,
                    "population_recognition": 1, "all": 1}  # the takes are measured already
    out = snakemake(workflow_copy, "--dry-run", "--configfile", str(soft)).stdout
    modes_inputs = re.findall(r"rule modes:\s*\n\s*input: ([^\n]*)", out)
    assert len(modes_inputs) == 3
    for a in ("ann", "bob", "population"):  # each basis softened along its own takes
        assert sum(f"results/{a}/displacements.h5" in line for line in modes_inputs) == 1, a


def _sheet(workdir, extra_rows=()):
    """A sample sheet of the run's own takes (the phantom's images, now read as a dataset on disk)."""
    rows = ["actor\texpression\ttake\tleft\tright"]
    for actor in ("ann", "bob"):
        rows.append(f"{actor}\tneutral\t\tactors/{actor}/neutral/left.png\tactors/{actor}/neutral/right.png")
        for expression in ("smile", "sad"):
            for take in ("take1", "take2"):
                d = f"actors/{actor}/{expression}/{take}"
                rows.append(f"{actor}\t{expression}\t{take}\t{d}/left.png\t{d}/right.png")
    sheet = workdir / "takes.tsv"
    sheet.write_text("\n".join(rows + list(extra_rows)) + "\n")
    config = workdir / "sheet.yaml"
    config.write_text(SMALL + f"dataset: resources/phantom\ntakes: {sheet}\n")
    return config


def test_a_sample_sheet_of_the_same_takes_has_nothing_to_redo(workflow_copy):
    assert planned_jobs(workflow_copy, "--configfile", str(_sheet(workflow_copy))) == {}


def test_adding_a_take_reruns_only_that_take_and_its_actors_coding(workflow_copy):
    new = workflow_copy / "resources" / "phantom" / "actors" / "bob" / "smile" / "take3"
    new.mkdir(exist_ok=True)
    for side in ("left", "right"):
        shutil.copy(new.parent / "take2" / f"{side}.png", new / f"{side}.png")
    d = "actors/bob/smile/take3"
    config = _sheet(workflow_copy, [f"bob\tsmile\ttake3\t{d}/left.png\t{d}/right.png"])
    jobs = planned_jobs(workflow_copy, "--configfile", str(config))
    # With two actors the population route runs too: the take joins the population's takes and coding, and no
    # face (the registrations and the population's face, hence its modes, stay).
    assert jobs == {"track": 1, "transfer": 1, "gather_displacements": 1, "project": 1, "gather_coordinates": 1,
                    "statistics": 2, "recognition": 1, "synthesis": 1, "carry": 1, "population_takes": 1,
                    "population_coordinates": 1, "population_recognition": 1, "all": 1}
    out = snakemake(workflow_copy, "--dry-run", "--configfile", str(config)).stdout
    outputs = [line.split(":", 1)[1] for line in out.splitlines() if line.strip().startswith("output:")]
    assert any("results/bob/takes/smile/take3/track.h5" in o for o in outputs)
    assert not any("results/ann/" in o for o in outputs)


def test_a_sequence_take_is_tracked_coded_and_read_frame_by_frame_and_reruns_nothing_else(workflow_copy):
    """Sequence takes in the sample sheet (ann's neutral, then her two smile takes: as folders of frames, and the
    same frames as two lossless videos at 20 frames/s) run their own five stages and nothing else; their frames are
    read with ann's statistics: neutral, then smile, and the videos' alike, and replayed on her avatar. What it adds is removed afterwards: the
    other tests compare the run's results with the default configuration's."""
    import cv2

    from facemodes.io.coordinates import read_coordinate_series_csv
    from facemodes.io.glb import read_glb
    from facemodes.io.video import write_video

    phantom = workflow_copy / "resources" / "phantom" / "actors" / "ann"
    series = workflow_copy / "results" / "ann" / "sequences"
    sources = ("neutral", "smile/take1", "smile/take2")
    try:
        (phantom / "smile" / "seq2").mkdir(parents=True, exist_ok=True)
        for side in ("left", "right"):
            frames = phantom / "smile" / "seq1" / side
            frames.mkdir(parents=True, exist_ok=True)
            for i, source in enumerate(sources, start=1):
                shutil.copy(phantom / source / f"{side}.png", frames / f"frame{i:06d}.png")
            write_video(phantom / "smile" / "seq2" / f"{side}.mkv",
                        [cv2.imread(str(phantom / s / f"{side}.png"), cv2.IMREAD_GRAYSCALE) for s in sources], 20.0)
        d, v = "actors/ann/smile/seq1", "actors/ann/smile/seq2"
        config = _sheet(workflow_copy, [f"ann\tsmile\tseq1\t{d}/left\t{d}/right",
                                        f"ann\tsmile\tseq2\t{v}/left.mkv\t{v}/right.mkv"])
        assert planned_jobs(workflow_copy, "--configfile", str(config)) == {
            "track_sequence": 2, "transfer_sequence": 2, "series": 2, "plot_series": 2, "replay": 2, "all": 1}
        snakemake(workflow_copy, "--configfile", str(config))
        takes, time_s, coordinates = read_coordinate_series_csv(series / "smile" / "seq1" / "series.csv")
        assert takes == ["smile/seq1"] * 3 and np.allclose(time_s, [0.0, 0.04, 0.08])
        assert np.linalg.norm(coordinates[0]) < 0.05 * np.linalg.norm(coordinates[1])
        log = (workflow_copy / "logs" / "plot_series" / "ann" / "smile" / "seq1.log").read_text()
        assert "read as neutral from 0.00 s, smile from 0.04 s" in log
        assert (series / "smile" / "seq1" / "series.png").stat().st_size > 0
        # The videos: the same frames (lossless) at their own rate.
        takes, time_s, from_video = read_coordinate_series_csv(series / "smile" / "seq2" / "series.csv")
        assert takes == ["smile/seq2"] * 3 and np.allclose(time_s, [0.0, 0.05, 0.1])
        assert np.allclose(from_video, coordinates, rtol=0, atol=1e-9 * np.abs(coordinates).max())
        log = (workflow_copy / "logs" / "plot_series" / "ann" / "smile" / "seq2.log").read_text()
        assert "read as neutral from 0.00 s, smile from 0.05 s" in log
        # The replay: the avatar's weights keyed at the frames' times, each frame's expression named.
        gltf, _ = read_glb(series / "smile" / "seq1" / "replay.glb")
        facts = gltf["extras"]["facemodes"]["sequence"]
        assert facts["take"] == "smile/seq1" and np.allclose(facts["time_s"], [0.0, 0.04, 0.08])
        assert facts["expression"] == ["neutral", "smile", "smile"]
        assert "smile/seq1" in {a["name"] for a in gltf["animations"]}
        assert (series / "smile" / "seq1" / "replay.html").stat().st_size > 0
    finally:
        shutil.rmtree(series, ignore_errors=True)
        for take in ("seq1", "seq2"):
            shutil.rmtree(phantom / "smile" / take, ignore_errors=True)


def test_adding_an_actor_reruns_only_that_actors_stages_its_registration_and_the_population(workflow_copy):
    new = workflow_copy / "resources" / "phantom" / "actors" / "cat"
    shutil.copytree(workflow_copy / "resources" / "phantom" / "actors" / "ann", new, dirs_exist_ok=True)
    rows = [f"cat\tneutral\t\tactors/cat/neutral/left.png\tactors/cat/neutral/right.png"] + [
        f"cat\t{e}\t{t}\tactors/cat/{e}/{t}/left.png\tactors/cat/{e}/{t}/right.png"
        for e in ("smile", "sad") for t in ("take1", "take2")]
    config = _sheet(workflow_copy, rows)
    jobs = planned_jobs(workflow_copy, "--configfile", str(config))
    assert jobs == {"reconstruct": 1, "repair": 1, "track": 4, "transfer": 4, "gather_displacements": 1,
                    "modes": 2, "calculix_deck": 1, "plot_modes": 2, "project": 4, "gather_coordinates": 1,
                    "statistics": 2, "recognition": 1, "synthesis": 1, "register": 1, "plot_registration": 1,
                    "carry": 1,
                    "population_face": 1, "population_takes": 1, "population_coordinates": 1,
                    "population_recognition": 1, "all": 1}
    out = snakemake(workflow_copy, "--dry-run", "--configfile", str(config)).stdout
    outputs = [line.split(":", 1)[1] for line in out.splitlines() if line.strip().startswith("output:")]
    assert not any("results/ann/" in o or "results/bob/" in o for o in outputs)
    assert any("results/population/modes.h5" in o for o in outputs)


def test_the_population_codes_both_actors_in_one_basis(workflow_copy):
    from facemodes.io.correspondence import read_correspondence
    from facemodes.io.displacements import read_displacements

    r = workflow_copy / "results"
    p, takes = read_coordinates(r / "population" / "coordinates.h5")
    assert sorted(takes) == sorted(f"{a}/{e}/take{t}" for a in ("ann", "bob") for e in ("smile", "sad")
                                   for t in (1, 2))
    population_basis = read_modes(r / "population" / "modes.h5")
    assert p.coordinates.shape == (8, population_basis.n_modes)
    face = read_displacements(r / "population" / "displacements.h5", len(population_basis.vertices),
                              population_basis.provenance["mesh_sha256"])
    # 400-node surfaces: the template's nodes lie on chords of the actor's coarse facets, a few tenths of a mm off,
    # and its face area (forehead, temples) reaches well past what the small images measure. The accuracy of a
    # registration is test_population.py's and bench/population.py's.
    assert (face.valid.mean(axis=1) > 0.1).all()
    for actor in ("ann", "bob"):
        c = read_correspondence(r / actor / "registration.h5")
        assert np.median(c.distance_mm[c.valid]) < 0.5 and c.valid.mean() > 0.25
    recognition = (r / "population" / "recognition.csv").read_text()
    assert recognition.startswith("# leave-one-actor-out accuracy")
    spread = (r / "population" / "spread.csv").read_text().splitlines()
    assert spread[1] == "expression,actors,takes,between_actor,within_actor,person_share" and len(spread) == 4
    assert (r / "population" / "figures" / "mode_shapes.png").stat().st_size > 10000
    assert (r / "ann" / "figures" / "registration.png").stat().st_size > 10000
    # Ann's smile on Bob's face, textured by his neutral.
    from facemodes.cli import main
    from facemodes.io.avatar import read_avatar_ply

    neutral = workflow_copy / "resources" / "phantom" / "actors" / "bob" / "neutral"
    out = workflow_copy / "transfer"
    assert main(["transfer-expression", str(r / "population" / "modes.h5"), str(r / "population" / "coordinates.h5"),
                 str(r / "bob" / "registration.h5"), str(r / "bob" / "face.ply"), "--expression", "ann/smile",
                 "--out", str(out), "--rig", str(r / "rig.json"), "--left", str(neutral / "left.png"), "--right",
                 str(neutral / "right.png")]) == 0
    _, _, moved = read_avatar_ply(out / "ann_smile.ply")
    assert 1.0 < np.linalg.norm(moved, axis=1).max() < 30.0
    assert (out / "transfer.glb").stat().st_size > 10000 and (out / "transfer.html").exists()


def test_a_bad_sample_sheet_is_refused_naming_its_line(workflow_copy):
    config = _sheet(workflow_copy, ["bob\tsmile\t\tleft.png\tright.png"])  # a take without a name
    run = snakemake(workflow_copy, "--dry-run", "--configfile", str(config), check=False)
    assert run.returncode != 0
    assert "takes.tsv, line 12" in run.stdout + run.stderr


def test_editing_a_module_reruns_the_rules_that_use_it(workflow_copy):
    # Snakemake 9 compares small inputs by checksum, so the content must change, not just the mtime.
    module = workflow_copy / "src" / "facemodes" / "report" / "figures.py"
    module.write_text(module.read_text() + "\n# an edit\n")
    # The accuracy's table page is written by io/csv, which report/figures.py does not reach.
    assert planned_jobs(workflow_copy) == {"plot_modes": 3, "statistics": 3, "recognition": 2, "synthesis": 2,
                                           "plot_calibration": 1, "plot_registration": 2,
                                           "population_recognition": 1, "all": 1}


def test_editing_the_phantom_does_not_rerun_the_calibration_of_a_dataset_on_disk(workflow_copy):
    # The phantom's images, now read as a dataset on disk (found by its layout, no sample sheet).
    config = workflow_copy / "on_disk.yaml"
    config.write_text(SMALL + "dataset: resources/phantom\n")
    package = workflow_copy / "src" / "facemodes"
    unedited = planned_jobs(workflow_copy, "--configfile", str(config))  # what earlier tests left to do
    assert "calibrate" not in unedited
    for edited, reruns_calibration in (("capture/phantom.py", False), ("capture/face.py", False),
                                       ("measure/calibrate.py", True), ("io/board.py", True)):
        module = package / edited
        before = module.read_text()
        module.write_text(before + "\n# an edit\n")
        try:
            jobs = planned_jobs(workflow_copy, "--configfile", str(config))
        finally:
            module.write_text(before)
        assert ("calibrate" in jobs) == reruns_calibration, (edited, jobs)
        if not reruns_calibration:  # nothing made from a dataset on disk depends on the phantom's code
            assert jobs == unedited, edited
    assert planned_jobs(workflow_copy, "--configfile", str(config)) == unedited  # the edits undone: nothing new


def test_a_config_typo_is_refused_at_start_naming_the_key(workflow_copy):
    typo = workflow_copy / "typo.yaml"
    typo.write_text("modes: {n_modez: 3}\n")
    run = snakemake(workflow_copy, "--dry-run", "--configfile", str(typo), check=False)
    assert run.returncode != 0
    assert "n_modez" in run.stdout + run.stderr


def h5_datasets(path):
    import h5py

    out = {}
    with h5py.File(path) as f:
        f.visititems(lambda name, item: out.__setitem__(name, item[()]) if isinstance(item, h5py.Dataset) else None)
    return out


def test_a_run_killed_halfway_recovers_to_the_same_numbers(workflow_copy, tmp_path):
    """A second run from scratch, killed with SIGKILL halfway, then finished by the documented recovery commands:
    every HDF5 dataset equals the uninterrupted first run's (timestamps aside), and no output is half-written."""
    import os
    import signal
    import time

    import h5py

    again = tmp_path / "again"
    again.mkdir()
    for item in ("Snakefile", "workflow", "scripts", "envs", "profiles", "config", "src"):
        src = workflow_copy / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, again / item)
    cmd = [SNAKEMAKE, "-s", str(again / "Snakefile"), "--directory", str(again), "--cores", "2"]
    run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 900
    while len(list((again / "results").glob("*/takes/*/*/track.h5"))) < 3 and run.poll() is None:
        assert time.time() < deadline, "the run never got halfway"
        time.sleep(0.5)
    os.killpg(run.pid, signal.SIGKILL)  # the scheduler and every job it started
    run.wait()
    assert not (again / "results" / "ann" / "coordinates.h5").exists()  # it was stopped halfway
    for path in (again / "results").rglob("*.h5"):  # whatever has its final name is whole
        with h5py.File(path) as f:
            assert len(f.keys()) > 0, path
    snakemake(again, "--unlock")
    snakemake(again, "--rerun-incomplete")
    files = sorted(p.relative_to(workflow_copy) for p in (workflow_copy / "results").rglob("*.h5"))
    assert len(files) >= 10
    for rel in files:
        first, second = h5_datasets(workflow_copy / rel), h5_datasets(again / rel)
        assert first.keys() == second.keys(), rel
        for name in first:
            a, b = first[name], second[name]
            same = np.array_equal(a, b, equal_nan=True) if np.asarray(a).dtype.kind == "f" else np.array_equal(a, b)
            assert same, (rel, name)


def test_keep_going_finishes_the_other_actors_and_the_log_names_the_bad_file(workflow_copy):
    image = workflow_copy / "resources" / "phantom" / "actors" / "bob" / "neutral" / "left.png"
    original = image.read_bytes()
    ann_figure = workflow_copy / "results" / "ann" / "figures" / "avatar.png"
    before = ann_figure.stat().st_mtime_ns
    try:
        image.write_bytes(b"corrupt")
        run = snakemake(workflow_copy, "--forcerun", "synthesis", "--keep-going", check=False)
        assert run.returncode != 0
        # The changed image reruns bob's reconstruction, which fails naming the file; ann's jobs still run.
        log = (workflow_copy / "logs" / "reconstruct" / "bob.log").read_text()
        assert str(image.relative_to(workflow_copy)) in log and "missing or not a readable image" in log
        assert "largest displacement" in (workflow_copy / "logs" / "synthesis" / "ann.log").read_text()
        assert ann_figure.stat().st_mtime_ns > before  # ann was redone in the same run
        assert not (workflow_copy / "results" / "bob" / "neutral" / "neutral.h5").exists()  # no half result kept
    finally:
        image.write_bytes(original)


def test_every_hdf5_file_the_workflow_writes_has_format_attributes_and_a_documented_layout(workflow_copy):
    """Each HDF5 file under results/ and resources/ names its format and version, a doc names that format, and
    every dataset's name appears in that doc as a path (digits standing for <NN>, dataN and the like)."""
    import re

    import h5py

    docs = [p.read_text() for p in (ROOT / "docs").glob("*.md")]
    files = sorted((workflow_copy / "results").rglob("*.h5")) + sorted((workflow_copy / "resources").rglob("*.h5"))
    formats = set()
    for path in files:
        with h5py.File(path) as f:
            fmt, version = f.attrs.get("format"), f.attrs.get("format_version")
            assert isinstance(fmt, str) and fmt.startswith("facemodes-") and version is not None, path
            leaves = set()
            f.visititems(lambda name, item: leaves.add(name.split("/")[-1]) if isinstance(item, h5py.Dataset)
                         else None)
        formats.add(fmt)
        text = "\n".join(d for d in docs if f"`{fmt}`" in d)
        assert text, f"{path}: no doc names its format {fmt}"
        paths = " ".join(re.findall(r"`(/[^`\n]*)`", text))  # the documented paths, as `/group/dataset`
        for leaf in leaves:
            pattern = "".join(r"(?:\d+|<?N+>?)" if part.isdigit() else re.escape(part)
                              for part in re.split(r"(\d+)", leaf) if part)
            assert re.search(rf"(?:/|\{{|,){pattern}(?:\W|$)", paths), f"{path}: dataset {leaf} ({fmt}) undocumented"
    assert {"facemodes-modes", "facemodes-animation", "facemodes-phantom-truth", "facemodes-semantic"} <= formats


def test_the_avatar_files_keep_what_the_docs_promise(workflow_copy):
    import meshio
    import pygltflib

    actor = workflow_copy / "results" / "ann"
    names, principal, _ = read_semantic(actor / "semantic.h5")
    assert names == ["smile", "sad"]
    vtu = meshio.read(actor / "modes.vtu")
    assert np.array_equal(vtu.field_data["frequency_hz"], read_modes(actor / "modes.h5").frequency_hz)
    for e, name in enumerate(names):
        points, _, d = read_avatar_ply(actor / "avatar" / f"{name}.ply")
        # The avatar is the measured mean expression, not a faint copy of it.
        assert np.allclose(np.linalg.norm(d, axis=1).max(), np.linalg.norm(principal[e], axis=1).max(), rtol=0.05)
    gltf = pygltflib.GLTF2().load(str(actor / "avatar.glb"))
    assert len(gltf.meshes[0].primitives[0].targets) == 2 and gltf.meshes[0].extras["targetNames"] == names
    page = (actor / "avatar.html").read_text()
    assert "https://" not in page and len(page) > (actor / "avatar.glb").stat().st_size
    assert "2 semantic coordinates" in (workflow_copy / "logs" / "synthesis" / "ann.log").read_text()
    assert (actor / "figures" / "avatar_fields.png").stat().st_size > 20000


def test_the_avatar_command_makes_the_workflows_avatar(workflow_copy, tmp_path):
    """Both doors onto avatar_files: `facemodes avatar` on the run's files writes the glTF, the viewer page and
    every expression's files the workflow's synthesis rule wrote, byte for byte."""
    from facemodes import cli

    actor = workflow_copy / "results" / "ann"
    neutral = workflow_copy / "resources" / "phantom" / "actors" / "ann" / "neutral"
    out = tmp_path / "avatar"
    assert cli.main(["avatar", str(actor / "modes.h5"), str(actor / "semantic.h5"), str(actor / "displacements.h5"),
                     str(workflow_copy / "results" / "rig.json"), str(neutral / "left.png"),
                     str(neutral / "right.png"), "--out", str(out)]) == 0
    assert (out / "avatar.glb").read_bytes() == (actor / "avatar.glb").read_bytes()
    assert "facemodes avatar" in (out / "avatar.html").read_text()
    made = sorted(p.name for p in (actor / "avatar").iterdir() if not p.name.startswith(".snakemake"))
    assert [name for name in made if not (out / name).is_file()] == []
    for name in made:
        if name.endswith(".ply"):  # its header holds a time stamp
            assert all(np.array_equal(a, b) for a, b in zip(read_avatar_ply(out / name),
                                                            read_avatar_ply(actor / "avatar" / name)))
        elif name.endswith(".obj"):
            assert (out / name).read_bytes() == (actor / "avatar" / name).read_bytes(), name
