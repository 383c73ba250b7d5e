"""CSV tables a spreadsheet, R or pandas opens: one writer (atomic, `\\n` line ends, an optional `#` comment
line first) and one reader (comment lines skipped)."""

from __future__ import annotations

import csv

from .atomic import replacing


def write_table(path, header, rows, comment: str | None = None) -> None:
    """`header` then `rows` (sequences of values, written with str()); atomic."""
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        if comment is not None:
            f.write(f"# {comment}\n")
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def read_table(path) -> list[list[str]]:
    """Every row of a table, the header first, `#` comment lines skipped."""
    with open(path, newline="") as f:
        return [r for r in csv.reader(line for line in f if not line.startswith("#"))]
