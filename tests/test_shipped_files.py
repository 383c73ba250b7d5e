"""Files the repo ships for users: the conda environment (held to pyproject's dependencies) and the example
sample sheet (valid against its schema, and the embedded phantom's layout)."""

import csv
import tomllib
from pathlib import Path

import jsonschema
import yaml
from packaging.requirements import Requirement

from facemodes import config

ROOT = Path(__file__).resolve().parents[1]
# What the environment may hold beyond pyproject: the interpreter, pip itself, CalculiX (Debian's calculix-ccx in
# the venv setup) and the package.
ENV_EXTRAS = {"python", "pip", "calculix"}


def _env_requirements() -> dict[str, str]:
    env = yaml.safe_load((ROOT / "envs" / "facemodes.yaml").read_text())
    out = {}
    for item in env["dependencies"]:
        entries = item["pip"] if isinstance(item, dict) else [item]
        for entry in entries:
            if entry.startswith("--editable"):
                continue
            # conda's "python=3.11" pins a version; the rest are PEP 508 specifiers as in pyproject
            req = Requirement(entry.replace("=", "==", 1) if "=" in entry and not any(
                op in entry for op in (">=", "<=", "==", "!=", "~=")) else entry)
            out[req.name.lower()] = str(req.specifier)
    return out


def test_the_conda_environment_holds_pyprojects_dependencies_with_their_bounds():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = {}
    for spec in project["dependencies"] + project["optional-dependencies"]["fast"]:
        req = Requirement(spec)
        wanted[req.name.lower()] = str(req.specifier)
    env = _env_requirements()
    missing = sorted(set(wanted) - set(env))
    assert not missing, f"envs/facemodes.yaml lacks {missing}"
    different = {n: (wanted[n], env[n]) for n in wanted if env[n] != wanted[n]}
    assert not different, f"bounds differ (pyproject, env): {different}"
    unknown = sorted(set(env) - set(wanted) - ENV_EXTRAS)
    assert not unknown, f"envs/facemodes.yaml has packages pyproject does not declare: {unknown}"


def test_the_example_sample_sheet_is_valid_and_lists_the_embedded_phantoms_takes():
    schema = yaml.safe_load((ROOT / "workflow" / "schemas" / "takes.schema.yaml").read_text())
    with open(ROOT / "config" / "takes.tsv", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    for row in rows:
        jsonschema.validate(row, schema)
    # The phantom the workflow makes from config/config.yaml, as a dataset on disk (docs/measurement-files.md).
    cfg = config.validate(yaml.safe_load((ROOT / "config" / "config.yaml").read_text()))
    expected = []
    for actor in cfg["face"]["actors"]:
        expected.append((actor, "neutral", "", f"actors/{actor}/neutral/left.png", f"actors/{actor}/neutral/right.png"))
        for e in cfg["phantom"]["expressions"]:
            for t in range(1, cfg["phantom"]["takes"] + 1):
                d = f"actors/{actor}/{e}/take{t}"
                expected.append((actor, e, f"take{t}", f"{d}/left.png", f"{d}/right.png"))
    assert [tuple(r[k] for k in ("actor", "expression", "take", "left", "right")) for r in rows] == expected
