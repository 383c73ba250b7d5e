"""The Snakemake workflow: lint, formatting, a small real run, and what reruns when something changes."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from facemodes.modes_file import read_modes

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SNAKEMAKE = str(BIN / "snakemake")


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


@pytest.fixture(scope="module")
def workflow_copy(tmp_path_factory):
    """The workflow with its own copy of the package sources (the code inputs), run once on a small config."""
    work = tmp_path_factory.mktemp("workflow")
    for item in ("Snakefile", "workflow", "scripts", "envs", "profiles", "config", "src"):
        src = ROOT / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, work / item)
    (work / "config" / "config.yaml").write_text(
        "face: {actors: [ann, bob], nodes: 400}\nphantom: {takes: 2, image_size: [480, 384], boards: 5}\nmodes: {n_modes: 8}\n"
    )
    snakemake(work)
    return work


def test_lint_and_format_are_clean():
    lint = subprocess.run([SNAKEMAKE, "--lint"], cwd=ROOT, capture_output=True, text=True)
    assert lint.returncode == 0, lint.stdout + lint.stderr
    assert "Congratulations" in lint.stdout + lint.stderr
    fmt = subprocess.run([str(BIN / "snakefmt"), "--check", "Snakefile", "workflow/"], cwd=ROOT,
                         capture_output=True, text=True)
    assert fmt.returncode == 0, fmt.stdout + fmt.stderr


def test_the_run_makes_every_actors_modes_and_figures(workflow_copy):
    for actor in ("ann", "bob"):
        basis = read_modes(workflow_copy / "results" / actor / "modes.h5")
        assert basis.n_modes == 8 and len(basis.vertices) == 400
        assert (workflow_copy / "results" / actor / "figures" / "mode_shapes.png").stat().st_size > 10000
        assert "*FREQUENCY" in (workflow_copy / "results" / actor / "calculix" / f"{actor}.inp").read_text()
        assert (workflow_copy / "benchmarks" / "modes" / f"{actor}.tsv").exists()
        table = (workflow_copy / "results" / actor / "statistics.csv").read_text().splitlines()
        assert table[0] == "expression,n_takes,reliability,mode,frequency_hz,mean,std"
        assert len(table) == 1 + 4 * 8  # four expressions, eight modes
        assert "accuracy" in (workflow_copy / "results" / actor / "recognition.csv").read_text()
        for name in ("smile", "anger"):
            assert (workflow_copy / "results" / actor / "avatar" / f"{name}.obj").exists()
            assert (workflow_copy / "results" / actor / "avatar" / f"{name}.gif").exists()
    # The two actors have different faces, hence different modes.
    a = read_modes(workflow_copy / "results" / "ann" / "modes.h5")
    b = read_modes(workflow_copy / "results" / "bob" / "modes.h5")
    assert abs(a.frequency_hz[0] / b.frequency_hz[0] - 1) > 1e-3
    assert planned_jobs(workflow_copy) == {}  # nothing left to do
    rig = __import__("json").loads((workflow_copy / "results" / "rig.json").read_text())
    assert rig["rms_px"] < 0.5 and all(v["used"] for v in rig["views"])


def test_changing_the_thickness_reruns_only_the_modal_bases_and_what_reads_them(workflow_copy):
    changed = workflow_copy / "thicker.yaml"
    changed.write_text("thickness: {upper_mm: 2.0}\n")
    jobs = planned_jobs(workflow_copy, "--configfile", str(changed))
    assert jobs == {"modes": 2, "plot_modes": 2, "calculix_deck": 2, "project": 2, "statistics": 2,
                    "recognition": 2, "synthesis": 2, "all": 1}


def test_editing_a_module_reruns_the_rules_that_use_it(workflow_copy):
    # Snakemake 9 compares small inputs by checksum, so the content must change, not just the mtime.
    module = workflow_copy / "src" / "facemodes" / "report.py"
    module.write_text(module.read_text() + "\n# an edit\n")
    assert planned_jobs(workflow_copy) == {"plot_modes": 2, "statistics": 2, "recognition": 2, "synthesis": 2,
                                           "calibrate": 1, "all": 1}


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


@pytest.mark.slow
def test_two_runs_give_the_same_numbers(workflow_copy, tmp_path):
    """A second run from scratch on the same data and config: every HDF5 dataset equal (timestamps aside)."""
    again = tmp_path / "again"
    again.mkdir()
    for item in ("Snakefile", "workflow", "scripts", "envs", "profiles", "config", "src"):
        src = workflow_copy / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, again / item)
    snakemake(again)
    files = sorted(p.relative_to(workflow_copy) for p in (workflow_copy / "results").rglob("*.h5"))
    assert len(files) >= 10
    for rel in files:
        first, second = h5_datasets(workflow_copy / rel), h5_datasets(again / rel)
        assert first.keys() == second.keys(), rel
        for name in first:
            assert np.array_equal(first[name], second[name]), (rel, name)


def test_keep_going_finishes_the_other_actors_and_the_log_names_the_bad_file(workflow_copy):
    image = workflow_copy / "resources" / "phantom" / "actors" / "bob" / "neutral" / "left.png"
    original = image.read_bytes()
    ann_figure = workflow_copy / "results" / "ann" / "figures" / "avatar.png"
    before = ann_figure.stat().st_mtime_ns
    try:
        image.write_bytes(b"corrupt")
        run = snakemake(workflow_copy, "--forcerun", "synthesis", "--keep-going", check=False)
        assert run.returncode != 0
        log = (workflow_copy / "logs" / "synthesis" / "bob.log").read_text()
        assert str(image.relative_to(workflow_copy)) in log and "missing or unreadable" in log
        assert "largest displacement" in (workflow_copy / "logs" / "synthesis" / "ann.log").read_text()
        assert ann_figure.stat().st_mtime_ns > before  # ann was redone in the same run
        assert not (workflow_copy / "results" / "bob" / "figures" / "avatar.png").exists()  # no half result kept
    finally:
        image.write_bytes(original)
