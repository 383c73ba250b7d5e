"""What made a file: the package and library versions and the configuration's checksum, as HDF5 attributes.

No timestamps or host names: two runs on the same data and configuration write the same attributes, so their
files compare equal."""

from __future__ import annotations

from importlib import metadata


def versions() -> dict:
    out = {}
    for name in ("facemodes", "numpy", "scipy", "h5py", "meshio", "opencv-python-headless", "pymeshlab", "pycolmap"):
        try:
            out[f"version_{name.split('-')[0]}"] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def provenance(config: dict | None = None, **extra) -> dict:
    """Attributes for an output file: versions, `config_sha256` of the whole validated configuration, `extra`."""
    from .. import config as cfg

    out = versions()
    if config is not None:
        out["config_sha256"] = cfg.checksum(cfg.validate(config))
    out.update({k: v for k, v in extra.items() if v is not None})
    return out
