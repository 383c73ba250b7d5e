# Configuration validation, the actors and takes of the run, and the input functions.
import csv
import glob
import os
from pathlib import Path

import jsonschema
import yaml
from snakemake.utils import validate

from facemodes.config import SCHEMA_PATH
from facemodes.config import validate as validate_config
from facemodes.fem.modal_basis import needs_takes
from facemodes.io.video import VIDEO_SUFFIXES
from facemodes.layout import code_files, script_modules

validate(config, schema=str(SCHEMA_PATH))
# and what JSON Schema lets through: NaN, infinities, all-zero directions
validate_config(config, "config")

ROOT = workflow.basedir
PHANTOM = "resources/phantom"


TAKES_SCHEMA = yaml.safe_load(
    open(os.path.join(ROOT, "workflow", "schemas", "takes.schema.yaml"))
)
COLUMNS = TAKES_SCHEMA["required"]
# Past this many, the rest of a badly wrong sheet or dataset would only scroll its first problems away.
MAX_PROBLEMS = 10


def _schema_problem(row):
    """What the takes schema refuses in a row, as `FIELD: what` (None if nothing)."""
    try:
        jsonschema.validate(row, TAKES_SCHEMA)
    except jsonschema.ValidationError as exc:
        return f"{exc.path[0]}: {exc.message}" if exc.path else exc.message
    return None


def _refuse(problems, where):
    """Stop the run at start-up with every problem found, one line each."""
    if problems:
        shown = problems[:MAX_PROBLEMS]
        if len(problems) > MAX_PROBLEMS:
            shown.append(f"{where}: and {len(problems) - MAX_PROBLEMS} more problems")
        raise ValueError("\n".join(shown))


def _lines(numbers):
    if len(numbers) == 1:
        return f"line {numbers[0]}"
    return "lines " + ", ".join(map(str, numbers[:-1])) + f" and {numbers[-1]}"


def _inside(path, dataset, folder_ok=False):
    """A sheet's image path normalised, or why it is not a file inside the dataset (or, with `folder_ok`, a
    sequence take's folder of frames). Judged as written, not through symlinks: a folder inside the dataset
    linked to another disk is a normal set-up.
    """
    norm = os.path.normpath(path)
    if os.path.isabs(path) or norm == os.pardir or norm.startswith(os.pardir + os.sep):
        return (
            None,
            f"is outside the dataset {dataset} (image paths are relative to it)",
        )
    if norm == os.curdir:
        return None, "is the dataset folder itself, not an image"
    if os.path.isdir(os.path.join(dataset, norm)) and not folder_ok:
        return None, "is a folder, not an image"
    return norm, None


def _sheet_problems(path, dataset, rows):
    """What no single row shows: the sheet's rows (line, row) checked together."""
    problems = []  # (first line, message), reported in line order

    def at(ns, what):
        problems.append((ns[0], f"{path}, {_lines(ns)}: {what}"))

    neutrals, takes, images = {}, {}, {}
    for n, r in rows:
        if r["expression"] == "neutral":
            neutrals.setdefault(r["actor"], []).append(n)
        else:
            takes.setdefault((r["actor"], r["expression"], r["take"]), []).append(n)
        sides = {}
        for side in ("left", "right"):
            sides[side], why = _inside(
                r[side], dataset, folder_ok=r["expression"] != "neutral"
            )
            if why:
                at([n], f"{side} image {r[side]} {why}")
        if sides["left"] is not None and sides["left"] == sides["right"]:
            at([n], f"left and right are the same image {r['left']}")
        kinds = {
            side: (
                "a folder of frames"
                if os.path.isdir(os.path.join(dataset, p))
                else "a video" if _is_video(p) else "an image"
            )
            for side, p in sides.items()
            if p is not None
        }
        if len(kinds) == 2 and kinds["left"] != kinds["right"]:
            at(
                [n],
                f"left {r['left']} is {kinds['left']} but right {r['right']} {kinds['right']}: give both "
                "as folders of frames, both as videos, or both as images",
            )
        for image in {p for p in sides.values() if p is not None}:
            images.setdefault(image, []).append(n)
    for actor, ns in neutrals.items():
        if len(ns) > 1:
            # Otherwise the last would silently be the one every take is measured against.
            at(ns, f"actor {actor} has {len(ns)} neutral rows: keep one")
    for (actor, expression, take), ns in takes.items():
        if len(ns) > 1:
            at(
                ns,
                f"take {actor}/{expression}/{take} is listed {len(ns)} times: keep one",
            )
    for actor in dict.fromkeys(a for a, _, _ in takes):
        if actor not in neutrals:
            first = min(n for (a, _, _), ns in takes.items() if a == actor for n in ns)
            at(
                [first],
                f"actor {actor} has takes but no neutral row (expression neutral, take empty)",
            )
    for image, ns in images.items():
        if len(ns) > 1:
            at(
                ns,
                f"image {image} is used by {len(ns)} rows: each take has images of its own",
            )
    return [message for _, message in sorted(problems, key=lambda p: p[0])]


def _trimmed(fields):
    while fields and not fields[-1].strip():
        fields = fields[:-1]
    return fields


def _sheet(path, dataset):
    """The sample sheet's rows, each validated against workflow/schemas/takes.schema.yaml and all of them together
    (_sheet_problems); image paths joined to the dataset."""
    problems, rows = [], []
    try:
        # utf-8-sig: a spreadsheet's byte-order mark is no part of the first column's name
        with open(path, newline="", encoding="utf-8-sig") as f:
            lines = list(csv.reader(f, delimiter="\t"))
    except UnicodeDecodeError as exc:
        _refuse(
            [f"{path}: not UTF-8 text (byte {exc.start}): save the sheet as UTF-8"],
            path,
        )
    except OSError as exc:
        _refuse(
            [f"{path}: the sample sheet cannot be read ({exc.strerror or exc})"], path
        )
    # Trailing empty cells (a spreadsheet's trailing tabs) are no columns.
    lines = [_trimmed(fields) for fields in lines]
    header = lines[0] if lines else []
    missing = [c for c in COLUMNS if c not in header]
    twice = sorted({c for c in header if header.count(c) > 1})
    if missing or twice:
        # Every row would fail for it: one line instead.
        _refuse(
            [
                f"{path}, line 1: "
                + (
                    f"column{'s' * (len(twice) > 1)} {', '.join(twice)} twice in the header"
                    if twice
                    else f"no column{'s' * (len(missing) > 1)} {', '.join(missing)} in the header"
                )
                + f" (expected {' '.join(COLUMNS)}, tab-separated)"
            ],
            path,
        )
    for n, fields in enumerate(lines[1:], start=2):
        if not any(field.strip() for field in fields):
            continue  # an empty line
        if len(fields) != len(header):
            problems.append(
                f"{path}, line {n}: {len(fields)} fields, the header has {len(header)} (tab-separated)"
            )
            continue
        row = dict(zip(header, fields))
        problem = _schema_problem(row)
        if problem:
            problems.append(f"{path}, line {n}: {problem}")
        else:
            rows.append((n, row))
    if not problems and not rows:
        problems.append(f"{path}: no rows (expected a neutral row and takes per actor)")
    _refuse(problems + _sheet_problems(path, dataset, rows), path)
    return [
        dict(
            row,
            **{
                s: os.path.join(dataset, os.path.normpath(row[s]))
                for s in ("left", "right")
            },
        )
        for _, row in rows
    ]


def _one_image(folder, side):
    """The folder's only image of a side (any suffix), or None; two (a stale left.png beside a new left.tif) are
    an error, since either could be the take."""
    found = sorted(glob.glob(os.path.join(folder, f"{side}.*")))
    if len(found) > 1:
        names = ", ".join(os.path.basename(p) for p in found)
        raise ValueError(f"{folder}: more than one {side} image ({names}): keep one")
    return found[0] if found else None


def _is_video(path):
    return Path(path).suffix.lower() in VIDEO_SUFFIXES


def _videos(left):
    """A found left video's sequence take: its left and right video files (the right one any video suffix)."""
    folder = os.path.dirname(left)
    right = [p for p in glob.glob(os.path.join(folder, "right.*")) if _is_video(p)]
    if len(right) > 1:
        names = ", ".join(sorted(os.path.basename(p) for p in right))
        raise ValueError(f"{folder}: more than one right video ({names}): keep one")
    return dict(
        left=left, right=right[0] if right else os.path.join(folder, "right.mkv")
    )


def _view(left):
    """A found left image's view: its left and right images (any suffix), each the only one of its side; a
    missing right one is reported when it is read."""
    folder = os.path.dirname(left)
    _one_image(folder, "left")
    return dict(
        left=left,
        right=_one_image(folder, "right") or os.path.join(folder, "right.png"),
    )


def _misplaced(dataset):
    """Folders holding images the layout does not find: each would silently be no take (or the wrong neutral)."""
    problems = {}
    actors = os.path.join(dataset, "actors")
    for image in sorted(glob.glob(os.path.join(actors, "*", "*", "*.*"))):
        folder = os.path.dirname(image)
        if (
            Path(image).stem in ("left", "right")
            and os.path.isfile(image)
            and os.path.basename(folder) != "neutral"
        ):
            problems[folder] = (
                f"{folder}: images outside a take's folder (expected {folder}/TAKE/left.png)"
            )
    for image in sorted(glob.glob(os.path.join(actors, "*", "neutral", "*", "*.*"))):
        folder = os.path.dirname(image)
        if Path(image).stem in ("left", "right") and os.path.isfile(image):
            neutral = os.path.dirname(folder)
            problems[folder] = (
                f"{folder}: images in a folder inside the neutral's (its images are {neutral}/left.png "
                "and right.png, a take's actors/ACTOR/EXPRESSION/TAKE/left.png)"
            )
    for right in sorted(
        glob.glob(os.path.join(actors, "*", "*", "*", "right.*"))
        + glob.glob(os.path.join(actors, "*", "neutral", "right.*"))
    ):
        folder = os.path.dirname(right)
        if not glob.glob(os.path.join(folder, "left.*")) and folder not in problems:
            problems[folder] = (
                f"{folder}: a right image but no left image (a view is found by its left image)"
            )
    return list(problems.values())


def _discovered(dataset):
    """Every take of a dataset laid out as docs/measurement-files.md says, each checked against the takes schema
    (its folders' names become wildcards); folders of images the layout would miss are refused.
    """
    rows = []
    for left in sorted(
        glob.glob(os.path.join(dataset, "actors", "*", "*", "*", "left.*"))
    ):
        actor, expression, take = os.path.dirname(left).split(os.sep)[-3:]
        if expression == "neutral":
            continue  # refused by _misplaced
        rows.append(
            dict(
                actor=actor,
                expression=expression,
                take=take,
                **(_videos(left) if _is_video(left) else _view(left)),
            )
        )
    # A sequence take: left/ and right/ folders of numbered frames in the take's folder.
    for left in sorted(
        glob.glob(os.path.join(dataset, "actors", "*", "*", "*", "left"))
    ):
        actor, expression, take = os.path.dirname(left).split(os.sep)[-3:]
        if os.path.isdir(left) and expression != "neutral":
            rows.append(
                dict(
                    actor=actor,
                    expression=expression,
                    take=take,
                    left=left,
                    right=os.path.join(os.path.dirname(left), "right"),
                )
            )
    for left in sorted(
        glob.glob(os.path.join(dataset, "actors", "*", "neutral", "left.*"))
    ):
        actor = os.path.dirname(left).split(os.sep)[-2]
        rows.append(
            dict(
                actor=actor,
                expression="neutral",
                take="",
                **_view(left),
            )
        )
    problems = _misplaced(dataset)
    for r in rows:
        problem = _schema_problem(r)
        if problem:
            problems.append(f"{os.path.dirname(r['left'])}: {problem}")
    _refuse(sorted(problems), dataset)
    return rows


def _phantom():
    """The embedded phantom's takes, known from the configuration (the phantom rule makes them)."""
    # A burst of frames per view is one multi-page TIFF (docs/phantom.md).
    ext = "tif" if config["phantom"]["frames"] > 1 else "png"
    rows = []
    for actor in config["face"]["actors"]:
        base = f"{PHANTOM}/actors/{actor}"
        rows.append(
            dict(
                actor=actor,
                expression="neutral",
                take="",
                left=f"{base}/neutral/left.{ext}",
                right=f"{base}/neutral/right.{ext}",
            )
        )
        for expression in config["phantom"]["expressions"]:
            for t in range(1, config["phantom"]["takes"] + 1):
                d = f"{base}/{expression}/take{t}"
                rows.append(
                    dict(
                        actor=actor,
                        expression=expression,
                        take=f"take{t}",
                        left=f"{d}/left.{ext}",
                        right=f"{d}/right.{ext}",
                    )
                )
    return rows


if config["dataset"] is None:
    if config["takes"] is not None:
        raise ValueError(
            "config: key takes: a sample sheet needs a dataset (key dataset) for its paths"
        )
    IS_PHANTOM, DATASET, ROWS = True, PHANTOM, _phantom()
else:
    IS_PHANTOM, DATASET = False, config["dataset"]
    ROWS = _sheet(config["takes"], DATASET) if config["takes"] else _discovered(DATASET)

NEUTRALS = {r["actor"]: r for r in ROWS if r["expression"] == "neutral"}
# A take whose sides are folders of numbered frames is a sequence take (docs/measurement-files.md): tracked frame
# by frame, coded with its actor's basis, read with its actor's statistics; the still takes make those.
SEQUENCES, TAKES = [], []
for r in ROWS:
    if r["expression"] != "neutral":
        sequence = os.path.isdir(r["left"]) or _is_video(r["left"])
        (SEQUENCES if sequence else TAKES).append(r)


def _frames(r):
    """A sequence take's frames as pairs of image files, or its two videos as one pair (opened and checked
    against each other); or what is wrong with them."""
    # Imported here: OpenCV, which the images module loads, costs every workflow's start-up otherwise.
    from facemodes.io.images import paired_frames
    from facemodes.io.video import StereoVideo

    try:
        if _is_video(r["left"]):
            StereoVideo(r["left"], r["right"]).close()
            return [(r["left"], r["right"])]
        return paired_frames(r["left"], r["right"], os.path.dirname(r["left"]))
    except ValueError as exc:
        return str(exc)


FRAMES = {(r["actor"], r["expression"], r["take"]): _frames(r) for r in SEQUENCES}
_refuse(sorted(f for f in FRAMES.values() if isinstance(f, str)), DATASET)
for r in SEQUENCES:
    if not any(t["actor"] == r["actor"] for t in TAKES):
        raise ValueError(
            f"{os.path.dirname(r['left'])}: actor {r['actor']} has sequence takes but no still take; its "
            "statistics, which read the sequences' frames, are made from still takes"
        )
FPS = config["phantom"]["fps"] if IS_PHANTOM else config["measure"]["fps"]
ACTORS = sorted(NEUTRALS, key=lambda a: [r["actor"] for r in ROWS].index(a))
if not ACTORS:
    raise ValueError(
        f"{DATASET}: no actor with a neutral (expected actors/ACTOR/neutral/left.png)"
    )
for r in TAKES:
    if r["actor"] not in NEUTRALS:
        raise ValueError(f"{DATASET}: actor {r['actor']} has takes but no neutral")
CALIBRATION = os.path.join(DATASET, "calibration")


def _recognisable(actor):
    """Leave-one-take-out recognition needs two expressions or more, each with two takes or more."""
    names = [r["expression"] for r in TAKES if r["actor"] == actor]
    return len(set(names)) >= 2 and all(names.count(n) >= 2 for n in names)


RECOGNISED = [a for a in ACTORS if _recognisable(a)]

# The population route (docs/population.md): with two actors or more unless registration.population says.
POPULATION_NAME = "population"
if POPULATION_NAME in ACTORS:
    raise ValueError(
        f"{DATASET}: an actor named {POPULATION_NAME!r}: the name of the population's results folder; rename it"
    )
POPULATION = (
    len(ACTORS) >= 2
    if config["registration"]["population"] is None
    else bool(config["registration"]["population"])
)
# A template of one's own (registration.template) is an input of the template rule: changing it reruns the route.
TEMPLATE_SOURCE = (
    [config["registration"]["template"]] if config["registration"]["template"] else []
)
# Leave one actor out needs two actors, and two expressions to tell apart.
POPULATION_RECOGNISED = (
    POPULATION and len(ACTORS) >= 2 and len(set(r["expression"] for r in TAKES)) >= 2
)


wildcard_constraints:
    actor="|".join(ACTORS + ([POPULATION_NAME] if POPULATION else [])),
    expression="|".join(
        sorted({r["expression"] for r in TAKES + SEQUENCES}) or ["none"]
    ),
    take="|".join(sorted({r["take"] for r in TAKES + SEQUENCES}) or ["none"]),


def package_code(script):
    """The package sources a rule's results depend on: the modules its script (scripts/SCRIPT.py) imports and every
    package module those import in turn, read from the source (facemodes.layout). Declared as inputs because
    Snakemake does not see modules imported by scripts; editing one reruns exactly the rules whose code reaches it
    (the phantom's modules do not reach the calibration of a dataset on disk)."""
    package = os.path.join(ROOT, "src", "facemodes")
    modules = script_modules(
        os.path.join(ROOT, "scripts", f"{script}.py"), root=Path(package)
    )
    return code_files(*modules, root=Path(package))


def neutral_images(wildcards):
    r = NEUTRALS[wildcards.actor]
    return {"left": r["left"], "right": r["right"]}


def take_row(wildcards):
    for r in TAKES:
        if (r["actor"], r["expression"], r["take"]) == (
            wildcards.actor,
            wildcards.expression,
            wildcards.take,
        ):
            return r
    raise ValueError(
        f"no take {wildcards.actor}/{wildcards.expression}/{wildcards.take}"
    )


def take_images(wildcards):
    r = take_row(wildcards)
    return {"left": r["left"], "right": r["right"]}


def sequence_fps(wildcards):
    """A sequence take's frame rate: measure.fps (the phantom's phantom.fps) for folders of frames; None, the
    container's own, for videos."""
    pairs = FRAMES[(wildcards.actor, wildcards.expression, wildcards.take)]
    return None if _is_video(pairs[0][0]) else FPS


def sequence_frames(wildcards):
    """A sequence take's frames, each an input (a frame added or changed reruns the sequence)."""
    pairs = FRAMES[(wildcards.actor, wildcards.expression, wildcards.take)]
    return {
        "left": [str(a) for a, _ in pairs],
        "right": [str(b) for _, b in pairs],
    }


def actor_takes(actor):
    return [r for r in TAKES if r["actor"] == actor]


def actor_take_files(name):
    """Every take's file `name` of the actor, in the sheet's order (input function)."""

    def files(wildcards):
        return [
            f"results/{r['actor']}/takes/{r['expression']}/{r['take']}/{name}"
            for r in actor_takes(wildcards.actor)
        ]

    return files


def actor_take_names(wildcards):
    return [f"{r['expression']}/{r['take']}" for r in actor_takes(wildcards.actor)]


def fitted_model(wildcards):
    """The fitted model fragment, an input of the rules that build the model when modes.fit is true."""
    if config["modes"]["fit"]:
        return {"model": f"results/{wildcards.actor}/model.yaml"}
    return {}


def softening_takes(wildcards):
    """The actor's takes, an input of modes when its basis is made from them (a softening, learned directions,
    or a fit, which may choose either)."""
    if needs_takes(config) or config["modes"]["fit"]:
        return {"displacements": f"results/{wildcards.actor}/displacements.h5"}
    return {}


def phantom_images():
    """Everything the phantom rule writes, as files (so that each image is an input of its own)."""
    return [r[side] for r in ROWS for side in ("left", "right")]


def all_outputs():
    return (
        [
            "results/rig.json",
            "results/figures/calibration.png",
        ]
        + expand(
            [
                "results/{actor}/neutral/neutral.ply",
                "results/{actor}/face.ply",
                "results/{actor}/modes.h5",
                "results/{actor}/modes.vtu",
                "results/{actor}/calculix/{actor}.inp",
                "results/{actor}/figures/mode_shapes.png",
                "results/{actor}/figures/frequencies.png",
                "results/{actor}/statistics.csv",
                "results/{actor}/figures/coordinates.png",
                "results/{actor}/figures/truncation.png",
                "results/{actor}/figures/avatar.png",
            ],
            actor=ACTORS,
        )
        + [
            f"results/{r['actor']}/sequences/{r['expression']}/{r['take']}/{name}"
            for r in SEQUENCES
            for name in ("series.csv", "series.png", "replay.glb", "replay.html")
        ]
        # Recognition tells an actor's expressions apart: none for an actor who gave one.
        + expand("results/{actor}/figures/confusion.png", actor=RECOGNISED)
        + (
            expand("results/{actor}/accuracy.{ext}", actor=ACTORS, ext=["csv", "html"])
            if IS_PHANTOM
            else []
        )
        + (
            expand("results/{actor}/figures/model_fit.png", actor=ACTORS)
            if config["modes"]["fit"]
            else []
        )
        + (
            [
                f"results/{POPULATION_NAME}/{name}"
                for name in [
                    "modes.h5",
                    "figures/mode_shapes.png",
                    "figures/frequencies.png",
                    "coordinates.csv",
                    "statistics.csv",
                    "figures/coordinates.png",
                    "figures/truncation.png",
                ]
                + (
                    ["recognition.csv", "spread.csv", "figures/confusion.png"]
                    if POPULATION_RECOGNISED
                    else []
                )
            ]
            + expand(
                "results/{actor}/{name}",
                actor=ACTORS,
                name=["registration.ply", "figures/registration.png"],
            )
            if POPULATION
            else []
        )
    )
