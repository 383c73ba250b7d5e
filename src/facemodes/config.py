"""Configuration: one JSON schema (config.schema.yaml beside this file) for the CLI and the workflow alike."""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import os
from pathlib import Path

import jsonschema
import yaml

SCHEMA_PATH = Path(__file__).with_name("config.schema.yaml")


class ConfigError(ValueError):
    """A configuration the schema refuses; the message names the file and the key."""


@functools.cache
def _schema() -> dict:
    # Parsed once per process: every option's help text reads a default from it (bench/startup.py times --help).
    return yaml.safe_load(SCHEMA_PATH.read_text())


@functools.cache
def _validator():
    return _with_defaults(jsonschema.Draft202012Validator)(_schema())


def _is_integer(checker, instance) -> bool:
    # JSON Schema's integer takes 6.0 too; the stages slice and count with it, where a float fails (n_modes: 6.0).
    return isinstance(instance, int) and not isinstance(instance, bool)


def _with_defaults(validator_class):
    validate_properties = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for key, sub in properties.items():
                if "default" in sub and key not in instance:
                    instance[key] = copy.deepcopy(sub["default"])
        yield from validate_properties(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_class, {"properties": set_defaults, "nonzero": _nonzero},
                                        type_checker=validator_class.TYPE_CHECKER.redefine("integer", _is_integer))


def _nonzero(validator, nonzero, instance, schema):
    """`nonzero: true` (this project's keyword): a direction, a vector that is not all zeros."""
    if nonzero and isinstance(instance, list) and instance and all(v == 0 for v in instance):
        yield jsonschema.ValidationError(f"{instance} is no direction (all zeros)")


def _not_finite(value, path=()):
    """The key path of the first NaN or infinite number in `value` (JSON Schema's ranges let them through: NaN
    compares false with every bound, and .inf passes a minimum), or None."""
    if isinstance(value, float) and not math.isfinite(value):
        return path
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found = _not_finite(item, (*path, key))
        if found is not None:
            return found
    return None


def key_schema(key: str) -> dict:
    """The schema of one configuration key, e.g. "modes.n_modes"."""
    node = _schema()
    for part in key.split("."):
        node = node["properties"][part]
    return copy.deepcopy(node)


def _short(message: str, most: int = 300) -> str:
    """A validator's message, which quotes the whole value, cut to a line's worth."""
    return message if len(message) <= most else f"{message[:most]}... (cut from {len(message)} characters)"


def check_value(value, key_schema_: dict, name: str):
    """`value` checked against one key's schema (ranges, types, enums; finite numbers only); raises ConfigError
    naming `name` (a command-line option or a key) and what is wrong. Returns `value`."""
    bad = _not_finite(value)
    if bad is not None:
        raise ConfigError(f"{name}: {value!r} is not a finite number")
    errors = list(_with_defaults(jsonschema.Draft202012Validator)(key_schema_).iter_errors(value))
    if errors:
        raise ConfigError(f"{name}: {_short(errors[0].message)}")
    return value


def validate(config: dict | None, source: str = "config") -> dict:
    """A copy of `config` with the schema's defaults filled in; raises ConfigError naming the offending key."""
    if config is not None and not isinstance(config, dict):
        raise ConfigError(f"{source}: not a configuration (a YAML mapping of sections such as modes: or phantom:; "
                          f"this holds a {type(config).__name__})")
    config = copy.deepcopy(config or {})
    errors = sorted(_validator().iter_errors(config), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        if not e.absolute_path and e.validator == "additionalProperties":  # another file given as --config
            unknown = sorted(set(config) - set(_schema()["properties"]))
            raise ConfigError(f"{source}: not a facemodes configuration: {_short(', '.join(map(str, unknown)), 120)} "
                              f"{'is no section' if len(unknown) == 1 else 'are no sections'} of it (its sections: "
                              f"{', '.join(_schema()['properties'])})")
        key = ".".join(str(p) for p in e.absolute_path) or "(top level)"
        raise ConfigError(f"{source}: key {key}: {_short(e.message)}")
    bad = _not_finite(config)
    if bad is not None:
        raise ConfigError(f"{source}: key {'.'.join(str(p) for p in bad)}: not a finite number")
    modes = config["modes"]
    if modes["softening"] > 0 and modes["solver"] == "calculix":
        # ccx gives translations only, and no deck can hold a stiffness lowered along measured fields.
        raise ConfigError(f"{source}: key modes.softening: {modes['softening']:g} needs the scipy solver's "
                          "rotations, not modes.solver calculix")
    return config


# What a configuration (or a fitted fragment) may be once YAML's aliases are expanded: the validation walks every
# value, and Python's recursion the nesting. A configuration has a few hundred values, a few levels deep.
MAX_YAML_VALUES = 100_000
MAX_YAML_DEPTH = 32


class _TooLarge(Exception):
    """A YAML document past MAX_YAML_VALUES or MAX_YAML_DEPTH; the message names the line."""


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a document that is nested too deep, or whose aliases expand it past
    MAX_YAML_VALUES values ("billion laughs": each of a few lines of anchors repeats the one before), or contain
    themselves, before anything walks the expanded tree."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._extent = {}  # id(node) -> (values, levels) of a composed node, its aliases expanded

    def compose_node(self, parent, index):
        event = self.peek_event()
        line = f"line {event.start_mark.line + 1}"
        if self._depth >= MAX_YAML_DEPTH:  # before the composer's recursion goes deeper
            raise _TooLarge(f"{line}: nested deeper than {MAX_YAML_DEPTH} levels")
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        extent = self._extent.get(id(node))
        if extent is None:
            if isinstance(event, yaml.AliasEvent):  # its anchor's node is still being composed
                raise _TooLarge(f"{line}: the alias *{event.anchor} is inside its own anchor's value (a value that "
                                "contains itself)")
            children = node.value if isinstance(node, yaml.SequenceNode) else \
                [n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode) else []
            extents = [self._extent[id(child)] for child in children]
            extent = self._extent[id(node)] = (1 + sum(e[0] for e in extents), 1 + max((e[1] for e in extents),
                                                                                        default=0))
        values, levels = extent
        if values > MAX_YAML_VALUES:
            raise _TooLarge(f"{line}: {values} values with its aliases (*name) expanded, over the "
                            f"{MAX_YAML_VALUES} a configuration may hold")
        if self._depth + levels > MAX_YAML_DEPTH:
            raise _TooLarge(f"{line}: nested deeper than {MAX_YAML_DEPTH} levels once its aliases are expanded")
        return node


# A configuration or a fitted fragment is a few kB; PyYAML reads about a megabyte a second, so a file much larger
# is no configuration, and would take minutes before it was found to be none.
MAX_YAML_BYTES = 1 << 20


def read_yaml(path) -> object:
    """A configuration file's (or a fitted fragment's) YAML, bounded (_BoundedLoader); ConfigError naming the file
    when it cannot be read, is no YAML, or is too large or too deep to be a configuration."""
    try:
        size = os.stat(path).st_size
        if size > MAX_YAML_BYTES:
            raise ConfigError(f"{path}: {size} bytes, more than a configuration holds (at most {MAX_YAML_BYTES})")
        with open(path, encoding="utf-8") as f:
            return yaml.load(f, Loader=_BoundedLoader)
    except _TooLarge as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot be read as YAML ({exc})") from exc


def load(path: str | Path | None = None) -> dict:
    """Read a YAML configuration (or none: all defaults) and validate it."""
    if path is None:
        return validate({})
    path = Path(path)
    return validate(read_yaml(path) or {}, str(path))


def checksum(config: dict) -> str:
    """A stable checksum of a configuration section, for provenance."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()


def default(key: str):
    """A configuration key's default: the schema's (config.schema.yaml), the one place defaults live."""
    return key_schema(key)["default"]


# The one mapping from the configuration to each stage's arguments, for the command line and the workflow's scripts
# alike: {entry point: {its keyword argument: the configuration key}}.
ARGUMENTS = {
    "measure_neutral": {"step": "measure.step_px", "radius": "measure.subset_radius_px",
                        "zncc_min": "measure.zncc_min", "near_mm": "measure.near_mm", "far_mm": "measure.far_mm",
                        "min_coverage": "measure.min_coverage"},
    "measure_take": {"radius": "measure.subset_radius_px", "zncc_min": "measure.zncc_min"},
    "measure_sequence": {"radius": "measure.subset_radius_px", "zncc_min": "measure.zncc_min"},
    "repair_file": {"target_nodes": "repair.target_nodes", "max_hole_fraction": "repair.max_hole_fraction",
                    "crop_radius_mm": "repair.crop_radius_mm"},
    "transfer_file": {"max_distance_mm": "repair.max_distance_mm"},
    "register_file": {"shape_modes": "registration.shape_modes", "max_distance_mm": "registration.max_distance_mm"},
    "project": {"tikhonov": "coding.tikhonov", "method": "coding.method", "energy": "coding.energy"},
    "read_live": {"max_points": "live.points", "n_modes": "live.n_modes", "sparse": "live.sparse_subsets",
                  "energy": "coding.energy",
                  "radius": "measure.subset_radius_px", "zncc_min": "measure.zncc_min",
                  "max_distance_mm": "repair.max_distance_mm"},
    "fit_model_file": {"ks": "fit.k", "n_modes": "modes.n_modes", "boundaries": "fit.boundaries",
                       "max_evaluations": "fit.max_evaluations", "map_exponents": "fit.map_exponents",
                       "softenings": "fit.softenings"},
    "write_dataset": {"seed": "phantom.seed", "takes": "phantom.takes", "image_size": "phantom.image_size",
                      "noise": "phantom.noise", "n_boards": "phantom.boards", "expression_names": "phantom.expressions",
                      "variation": "phantom.variation", "head_motion_deg": "phantom.head_motion_deg",
                      "head_motion_mm": "phantom.head_motion_mm", "face_model": "phantom.face",
                      "expression_shapes": "phantom.expression_shapes", "frames": "phantom.frames",
                      "frames_per_take": "phantom.frames_per_take", "fps": "phantom.fps",
                      "sequence_video": "phantom.sequence_video"},
}


def arguments(config: dict, entry: str) -> dict:
    """The keyword arguments of `entry` (a key of ARGUMENTS) from a validated configuration, or from the sections of
    one that a workflow rule declares as its params ({"measure": ...})."""
    out = {}
    for argument, key in ARGUMENTS[entry].items():
        value = config
        for part in key.split("."):
            value = value[part]
        out[argument] = value
    return out
