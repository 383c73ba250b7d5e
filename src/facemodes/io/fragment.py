"""The fitted model, MODEL.yaml: a configuration fragment (YAML; the keys fit-model chose, over the configuration
section by section) with its search summarised in comment lines first; docs/configuration.md. Made by
facemodes.coding.model_fit.fit_model_file."""

from __future__ import annotations

from .atomic import replacing
from .format import Description, Format

FIRST_LINE = "# facemodes fit-model"  # how a fragment starts (then ': ' and what it was fitted to)


def write_fragment(path, fragment: dict, comments: list[str]) -> None:
    """The fragment as YAML, after `comments` (lines without their '# ', the first of them FIRST_LINE's); atomic."""
    import yaml

    class Dumper(yaml.SafeDumper):
        # A value met twice (one regions list in two sections) written twice, not as an anchor and its alias: the
        # fragment reads as the configuration it is.
        def ignore_aliases(self, data):
            return True

    lines = [f"# {c}" for c in comments]
    if not lines or not lines[0].startswith(FIRST_LINE):
        raise ValueError(f"{path}: a fitted model fragment's first comment is {FIRST_LINE[2:]!r}")
    with replacing(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n" + yaml.dump(fragment, Dumper=Dumper, sort_keys=False))


def read_fragment(path) -> dict:
    """The fragment's keys: {section: {key: value}}, as the configuration takes them; read as a configuration
    is (facemodes.config.read_yaml: too large or too deep is refused)."""
    from ..config import ConfigError, read_yaml

    data = read_yaml(path) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a fitted model fragment must be a mapping of configuration sections")
    return data


# ---------------------------------------------------------------- what `facemodes info` says of it


def _is_fragment(path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline().startswith(FIRST_LINE)


def _describe_fragment(path) -> Description:
    fragment = read_fragment(path)
    with open(path, encoding="utf-8") as f:
        comments = [line[2:].rstrip() for line in f if line.startswith("# ")]
    keys = [f"{section}.{key}" for section, values in fragment.items()
            for key in (values if isinstance(values, dict) else [""])]
    return comments[1:] + [f"keys: {', '.join(k.rstrip('.') for k in keys)}"], \
        {"fitted_to": comments[0].removeprefix(FIRST_LINE[2:]).lstrip(": ")}


FORMATS = (Format("model-fragment", "fitted model (configuration fragment)", _describe_fragment,
                  suffixes=(".yaml", ".yml"), test=_is_fragment),)
