"""The sample sheet and the discovered dataset are checked as a whole before any job runs: each problem is one
console line naming the file (or folder), the line(s) and what is wrong. Dry runs only, on empty image files: the
checks run when the workflow is read, before Snakemake looks at any image."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from test_workflow import ROOT, SMALL, snakemake

HEADER = "actor\texpression\ttake\tleft\tright"


def row(actor, expression, take, left=None, right=None):
    d = f"actors/{actor}/{expression}" + (f"/{take}" if take else "")
    return "\t".join((actor, expression, take, left or f"{d}/left.png", right or f"{d}/right.png"))


GOOD = [row("ann", "neutral", ""), row("ann", "smile", "take1"), row("ann", "smile", "take2"),
        row("bob", "neutral", ""), row("bob", "smile", "take1")]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """The workflow (its own copy, as tests/test_workflow.py's) and a dataset of empty images of GOOD's takes, with
    actor cid's folder a link to another disk (a lab's usual set-up)."""
    work = tmp_path_factory.mktemp("sheet")
    for item in ("Snakefile", "workflow", "scripts", "envs", "profiles", "config", "src"):
        src = ROOT / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, work / item)
    (work / "config" / "config.yaml").write_text(SMALL)
    make_dataset(work / "data", ["ann/neutral", "ann/smile/take1", "ann/smile/take2", "bob/neutral",
                                 "bob/smile/take1"])
    elsewhere = tmp_path_factory.mktemp("other_disk")
    make_dataset(elsewhere, ["cid/neutral"])
    os.symlink(elsewhere / "actors" / "cid", work / "data" / "actors" / "cid")
    return work


def make_dataset(root, folders):
    (root / "calibration").mkdir(parents=True, exist_ok=True)
    for folder in folders:
        (root / "actors" / folder).mkdir(parents=True, exist_ok=True)
        for side in ("left", "right"):
            (root / "actors" / folder / f"{side}.png").touch()


def dry_run(workdir, name, config):
    path = workdir / f"{name}.yaml"
    path.write_text(SMALL + config)
    return snakemake(workdir, "--dry-run", "--configfile", str(path), check=False)


def sheet_run(workdir, name, rows):
    sheet = workdir / f"{name}.tsv"
    sheet.write_text("\n".join([HEADER, *rows]) + "\n")
    return dry_run(workdir, name, f"dataset: data\ntakes: {sheet}\n")


def refused(run, *says):
    """The console lines holding every one of `says` (the file, the line(s), what is wrong): at least one."""
    assert run.returncode != 0, run.stdout[-2000:]
    console = run.stdout + run.stderr
    lines = [line for line in console.splitlines() if all(s in line for s in says)]
    assert lines, f"no line says {says}:\n{console[-3000:]}"
    return console


def test_a_second_neutral_for_an_actor_is_refused_naming_both_lines(workdir):
    # A smile listed as ann's neutral: every take would be measured against it.
    second = row("ann", "neutral", "", "actors/ann/smile/take2/left.png", "actors/ann/smile/take2/right.png")
    run = sheet_run(workdir, "two_neutrals", GOOD[:2] + [second] + GOOD[3:])
    refused(run, "two_neutrals.tsv, lines 2 and 4", "neutral", "ann")


def test_the_same_take_twice_is_refused_naming_both_lines(workdir):
    again = row("ann", "smile", "take1", "actors/ann/smile/take2/left.png", "actors/ann/smile/take2/right.png")
    run = sheet_run(workdir, "same_take", GOOD[:2] + [again] + GOOD[3:])
    refused(run, "same_take.tsv, lines 3 and 4", "ann/smile/take1")


@pytest.mark.parametrize("side, path", [("left", "../../../etc/passwd"), ("right", "/etc/shadow"),
                                        ("left", "actors/../../outside.png")])
def test_an_image_outside_the_dataset_is_refused_but_a_symlinked_folder_inside_is_not(workdir, side, path):
    bad = row("ann", "smile", "take1", **{side: path})
    run = sheet_run(workdir, "outside", [GOOD[0], bad, row("cid", "neutral", "")])  # cid's folder is a link
    console = refused(run, "outside.tsv, line 3:", side, path, "outside the dataset")
    named = [line for line in console.splitlines() if "outside.tsv, line" in line]
    assert all("outside.tsv, line 3:" in line for line in named), named


@pytest.mark.parametrize("rows, says", [
    # ann's take1 images again as take2's (written another way: the same file)
    ([row("ann", "neutral", ""), row("ann", "smile", "take1"),
      row("ann", "smile", "take2", "actors/ann/smile/./take1/left.png")], ("lines 3 and 4", "left.png")),
    ([row("ann", "neutral", ""), row("ann", "smile", "take1", right="actors/ann/smile/take1/left.png")],
     ("line 3:", "left and right", "actors/ann/smile/take1/left.png")),
], ids=["two rows", "both sides of a row"])
def test_one_image_in_two_places_is_refused(workdir, rows, says):
    run = sheet_run(workdir, "one_image", rows)
    refused(run, "one_image.tsv, " + says[0], *says[1:])


def test_a_sheet_that_is_not_tab_separated_is_refused_in_one_line(workdir):
    sheet = workdir / "commas.tsv"
    sheet.write_text("\n".join(r.replace("\t", ",") for r in [HEADER, *GOOD]) + "\n")
    run = dry_run(workdir, "commas", f"dataset: data\ntakes: {sheet}\n")
    console = refused(run, "commas.tsv, line 1:", "tab-separated")
    assert "commas.tsv, line 2" not in console  # not one line per row for the header's fault


def test_an_actor_with_takes_but_no_neutral_row_is_named_by_its_line(workdir):
    run = sheet_run(workdir, "no_neutral", GOOD[:3] + GOOD[4:])
    refused(run, "no_neutral.tsv, line 5", "bob", "no neutral")


def test_a_discovered_neutral_with_a_folder_inside_is_refused_naming_it(workdir):
    # Found as ann's neutral when actors/ann/neutral/ holds no images of its own.
    make_dataset(workdir / "found_old", ["ann/neutral", "ann/neutral/old", "ann/smile/take1"])
    run = dry_run(workdir, "found_old", "dataset: found_old\n")
    refused(run, str(Path("found_old", "actors", "ann", "neutral", "old")), "neutral")


def test_a_discovered_folder_whose_name_the_workflow_cannot_use_is_refused_naming_it(workdir):
    make_dataset(workdir / "found_name", ["ann/neutral", "ann/smile (old)/take1"])
    run = dry_run(workdir, "found_name", "dataset: found_name\n")
    refused(run, str(Path("found_name", "actors", "ann", "smile (old)", "take1")), "expression", "smile (old)")


def test_a_discovered_take_with_a_right_image_but_no_left_is_refused_naming_it(workdir):
    # Without a left image the take would not be found at all.
    make_dataset(workdir / "found_right", ["ann/neutral", "ann/smile/take1", "ann/smile/take2"])
    (workdir / "found_right" / "actors" / "ann" / "smile" / "take2" / "left.png").unlink()
    run = dry_run(workdir, "found_right", "dataset: found_right\n")
    refused(run, str(Path("found_right", "actors", "ann", "smile", "take2")), "no left image")


def _frames(folder, numbers):
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True, exist_ok=True)
        for n in numbers[side]:
            (folder / side / f"frame{n:06d}.png").touch()


def test_a_discovered_sequence_take_is_planned_and_one_whose_frames_do_not_pair_is_refused(workdir):
    make_dataset(workdir / "found_seq", ["ann/neutral", "ann/smile/take1"])
    _frames(workdir / "found_seq" / "actors" / "ann" / "smile" / "seq1", {"left": [1, 2, 3], "right": [1, 2, 3]})
    run = dry_run(workdir, "found_seq", "dataset: found_seq\n")
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "results/ann/sequences/smile/seq1/series.png" in run.stdout
    # Two videos make a sequence take too, found by their names; two that do not pair are refused at start.
    from facemodes.io.video import write_video

    seq2 = workdir / "found_seq" / "actors" / "ann" / "smile" / "seq2"
    seq2.mkdir()
    frame = np.zeros((16, 16), np.uint8)
    for side in ("left", "right"):
        write_video(seq2 / f"{side}.mkv", [frame] * 3, 25.0)
    run = dry_run(workdir, "found_seq", "dataset: found_seq\n")
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "results/ann/sequences/smile/seq2/series.png" in run.stdout
    write_video(seq2 / "right.mkv", [frame] * 2, 25.0)
    refused(dry_run(workdir, "found_seq", "dataset: found_seq\n"),
            str(Path("found_seq", "actors", "ann", "smile", "seq2", "left.mkv")), "3 frames against 2")
    shutil.rmtree(seq2)
    _frames(workdir / "found_seq" / "actors" / "ann" / "smile" / "seq1", {"left": [4], "right": []})
    run = dry_run(workdir, "found_seq", "dataset: found_seq\n")
    refused(run, str(Path("found_seq", "actors", "ann", "smile", "seq1")), "frame 4 is in left/ but not in right/")
    # An actor with sequences but no still take has no statistics to read them with.
    make_dataset(workdir / "only_seq", ["ann/neutral"])
    _frames(workdir / "only_seq" / "actors" / "ann" / "smile" / "seq1", {"left": [1, 2], "right": [1, 2]})
    refused(dry_run(workdir, "only_seq", "dataset: only_seq\n"), "seq1", "no still take")


def _written(workdir, name, text, encoding="utf-8"):
    sheet = workdir / f"{name}.tsv"
    sheet.write_bytes(text.encode(encoding))
    return dry_run(workdir, name, f"dataset: data\ntakes: {sheet}\n")


def test_a_spreadsheets_sheet_with_a_bom_crlf_trailing_tabs_and_empty_lines_is_read(workdir):
    text = "\ufeff" + "\r\n".join([HEADER + "\t", *(r + "\t\t" for r in GOOD[:3]), "", *GOOD[3:]]) + "\r\n"
    run = _written(workdir, "spreadsheet", text)
    assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]


@pytest.mark.parametrize("text, encoding, says", [
    ("\n".join([HEADER, *GOOD]).replace("ann", "ännchen"), "latin-1", ("latin.tsv: not UTF-8 text",)),
    ("\n".join([HEADER.replace("right", "left"), *GOOD]), "utf-8", ("latin.tsv, line 1:", "left twice")),
    ("\n".join([HEADER, GOOD[0], "ann\tsmile\ttake1", *GOOD[3:]]), "utf-8",
     ("latin.tsv, line 3:", "3 fields, the header has 5")),
    ("\n".join([HEADER, GOOD[0], row("ann", "smile", "take1", left="actors/ann/smile"), *GOOD[3:]]), "utf-8",
     ("latin.tsv, line 3:", "left actors/ann/smile is a folder", "but right")),
], ids=["not utf-8", "a column twice", "a short row", "a folder as image"])
def test_a_sheet_that_cannot_be_read_as_written_is_named_with_why(workdir, text, encoding, says):
    refused(_written(workdir, "latin", text, encoding), *says)
