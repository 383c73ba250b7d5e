"""The per-actor expression statistics (HDF5, and a long CSV table); layout in docs/coding-files.md."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .atomic import replacing
from .csv import read_table, write_table
from .format import Datasets, Description, Format, hdf5_attributes, open_hdf5
from .header import is_format, write_header


STATISTICS_FORMAT = "facemodes-statistics"
STATISTICS_VERSION = 1
TABLE_COLUMNS = ("expression", "n_takes", "reliability", "mode", "frequency_hz", "mean", "std")


@dataclass
class ExpressionStatistics:
    expressions: list[str]
    n_takes: np.ndarray  # (E,)
    mean: np.ndarray  # (E, k)
    std: np.ndarray  # (E, k), sample standard deviation over takes (0 with one take)
    reliability: np.ndarray  # (E,) |std| / |mean|: spread of the actor's expression relative to its mean



def write_statistics(h5_path, csv_path, stats: ExpressionStatistics, frequency_hz=None, attrs=None) -> None:
    """Per-actor expression statistics as HDF5 and as a long CSV table (expression, mode, frequency, mean, std)
    that a spreadsheet opens; both written atomically."""
    with replacing(h5_path) as tmp, h5py.File(tmp, "w") as f:
        write_header(f.attrs, STATISTICS_FORMAT, STATISTICS_VERSION, attrs)
        opts = dict(track_times=False)
        f.create_dataset("expressions", data=np.array(stats.expressions, dtype=h5py.string_dtype()), **opts)
        for name in ("n_takes", "mean", "std", "reliability"):
            f.create_dataset(name, data=getattr(stats, name), **opts)
    k = stats.mean.shape[1]
    freq = np.full(k, np.nan) if frequency_hz is None else np.asarray(frequency_hz)[:k]
    rows = [(name, stats.n_takes[e], f"{stats.reliability[e]:.6g}", i + 1, f"{freq[i]:.6g}", f"{stats.mean[e, i]:.9g}",
             f"{stats.std[e, i]:.9g}") for e, name in enumerate(stats.expressions) for i in range(k)]
    write_table(csv_path, TABLE_COLUMNS, rows)



def read_statistics(path) -> ExpressionStatistics:
    """The statistics file that write_statistics writes, refused (one line) unless whole: its storage and its
    datasets' shapes checked before they are read, its numbers finite (a reliability may be infinite: a mean of
    zero)."""
    with open_hdf5(path) as f:
        if not is_format(f.attrs, STATISTICS_FORMAT):
            raise ValueError(f"{path}: not a facemodes statistics file")
        d = Datasets(f, path)
        d.expect("expressions", ("E",), "text")
        d.expect("n_takes", ("E",), "integer")
        d.expect("mean", ("E", "k"))
        d.expect("std", ("E", "k"))
        d.expect("reliability", ("E",))
        stats = ExpressionStatistics(d.text("expressions"), d.read("n_takes"), d.read("mean", finite=True),
                                     d.read("std", finite=True), d.read("reliability"))
        d.finite("reliability", stats.reliability, allow_inf=True)
        return stats


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_statistics(path) -> Description:
    s = read_statistics(path)
    return [f"{len(s.expressions)} expressions, {s.mean.shape[1]} coordinates each",
            *(f"{e}: {n} takes, reliability {r:.3g}" for e, n, r in zip(s.expressions, s.n_takes, s.reliability))
            ], hdf5_attributes(path)


def _describe_table(path) -> Description:
    rows = read_table(path)
    beside = Path(path).with_suffix(".h5")
    return [f"{len({r[0] for r in rows[1:]})} expressions, {len(rows) - 1} rows (expression x mode)"] + (
        [f"provenance: in {beside.name} beside it"] if beside.exists() else []), {}


FORMATS = (Format(STATISTICS_FORMAT, "expression statistics", _describe_statistics, recorded="hdf5"),
           Format("statistics-table", "expression statistics table", _describe_table,
                  first_line=",".join(TABLE_COLUMNS)))
