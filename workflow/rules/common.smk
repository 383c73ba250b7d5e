# Configuration validation, the actors and takes of the run, and the input functions.
import os

from snakemake.utils import validate

from facemodes.config import SCHEMA_PATH

validate(config, schema=str(SCHEMA_PATH))

ACTORS = config["face"]["actors"]
ROOT = workflow.basedir


wildcard_constraints:
    actor="|".join(ACTORS),


def package_code(*modules):
    """The package modules a rule's science comes from: declared as inputs, because Snakemake does not see
    modules imported by scripts and editing one must rerun the rules that use it."""
    return [os.path.join(ROOT, "src", "facemodes", f"{m}.py") for m in modules]


def actor_seed(wildcards):
    """Each embedded actor gets its own face shape, seeded by its position in the configuration."""
    return ACTORS.index(wildcards.actor) + 1


def all_outputs():
    return [
        "resources/phantom",
        "results/rig.json",
        "results/figures/calibration.png",
    ] + expand(
        [
            "results/{actor}/modes.h5",
            "results/{actor}/modes.vtu",
            "results/{actor}/calculix/{actor}.inp",
            "results/{actor}/figures/mode_shapes.png",
            "results/{actor}/figures/frequencies.png",
            "results/{actor}/statistics.csv",
            "results/{actor}/figures/coordinates.png",
            "results/{actor}/figures/truncation.png",
            "results/{actor}/figures/confusion.png",
            "results/{actor}/figures/avatar.png",
        ],
        actor=ACTORS,
    )
