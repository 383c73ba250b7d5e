"""Configuration: one JSON schema (config.schema.yaml beside this file) for the CLI and the workflow alike."""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import jsonschema
import yaml

SCHEMA_PATH = Path(__file__).with_name("config.schema.yaml")


class ConfigError(ValueError):
    """A configuration the schema refuses; the message names the file and the key."""


def schema() -> dict:
    return yaml.safe_load(SCHEMA_PATH.read_text())


def _with_defaults(validator_class):
    validate_properties = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for key, sub in properties.items():
                if "default" in sub and key not in instance:
                    instance[key] = copy.deepcopy(sub["default"])
        yield from validate_properties(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_class, {"properties": set_defaults})


def validate(config: dict | None, source: str = "config") -> dict:
    """A copy of `config` with the schema's defaults filled in; raises ConfigError naming the offending key."""
    config = copy.deepcopy(config or {})
    validator = _with_defaults(jsonschema.Draft202012Validator)(schema())
    errors = sorted(validator.iter_errors(config), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        key = ".".join(str(p) for p in e.absolute_path) or "(top level)"
        raise ConfigError(f"{source}: key {key}: {e.message}")
    return config


def load(path: str | Path | None = None) -> dict:
    """Read a YAML configuration (or none: all defaults) and validate it."""
    if path is None:
        return validate({})
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot be read as YAML ({exc})") from exc
    return validate(data, str(path))


def checksum(config: dict) -> str:
    """A stable checksum of a configuration section, for provenance."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()
