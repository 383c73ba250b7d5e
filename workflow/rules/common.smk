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
from facemodes.layout import code_files, script_modules

validate(config, schema=str(SCHEMA_PATH))
# and what JSON Schema lets through: NaN, infinities, all-zero directions
validate_config(config, "config")

ROOT = workflow.basedir
PHANTOM = "resources/phantom"


def _sheet(path, dataset):
    """The sample sheet's rows, validated against workflow/schemas/takes.schema.yaml; paths relative to the
    dataset."""
    schema = yaml.safe_load(
        open(os.path.join(ROOT, "workflow", "schemas", "takes.schema.yaml"))
    )
    rows = []
    with open(path, newline="") as f:
        for n, row in enumerate(csv.DictReader(f, delimiter="\t"), start=2):
            try:
                jsonschema.validate(row, schema)
            except jsonschema.ValidationError as exc:
                raise ValueError(f"{path}, line {n}: {exc.message}") from None
            for side in ("left", "right"):
                row[side] = os.path.join(dataset, row[side])
            rows.append(row)
    return rows


def _one_image(folder, side):
    """The folder's only image of a side (any suffix), or None; two (a stale left.png beside a new left.tif) are
    an error, since either could be the take."""
    found = sorted(glob.glob(os.path.join(folder, f"{side}.*")))
    if len(found) > 1:
        names = ", ".join(os.path.basename(p) for p in found)
        raise ValueError(f"{folder}: more than one {side} image ({names}): keep one")
    return found[0] if found else None


def _view(left):
    """A found left image's view: its left and right images (any suffix), each the only one of its side; a
    missing right one is reported when it is read."""
    folder = os.path.dirname(left)
    _one_image(folder, "left")
    return dict(
        left=left,
        right=_one_image(folder, "right") or os.path.join(folder, "right.png"),
    )


def _discovered(dataset):
    """Every take of a dataset laid out as docs/measurement-files.md says."""
    rows = []
    for left in sorted(
        glob.glob(os.path.join(dataset, "actors", "*", "*", "*", "left.*"))
    ):
        actor, expression, take = os.path.dirname(left).split(os.sep)[-3:]
        rows.append(
            dict(
                actor=actor,
                expression=expression,
                take=take,
                **_view(left),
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
TAKES = [r for r in ROWS if r["expression"] != "neutral"]
ACTORS = sorted(NEUTRALS, key=lambda a: [r["actor"] for r in ROWS].index(a))
if not ACTORS:
    raise ValueError(
        f"{DATASET}: no actor with a neutral (expected actors/ACTOR/neutral/left.png)"
    )
for r in TAKES:
    if r["actor"] not in NEUTRALS:
        raise ValueError(f"{DATASET}: actor {r['actor']} has takes but no neutral")
CALIBRATION = os.path.join(DATASET, "calibration")
RECOGNISED = [
    a for a in ACTORS if len({r["expression"] for r in TAKES if r["actor"] == a}) >= 2
]


wildcard_constraints:
    actor="|".join(ACTORS),
    expression="|".join(sorted({r["expression"] for r in TAKES}) or ["none"]),
    take="|".join(sorted({r["take"] for r in TAKES}) or ["none"]),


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
    )
