"""CSV tables a spreadsheet, R or pandas opens: one writer (atomic, `\\n` line ends, an optional `#` comment
line first) and one reader (comment lines skipped); and the tables that have no module of their own: the sample
sheet (TSV, the workflow's input), the accuracy table against the phantom's truth, the recognition's confusion
matrix and a table shown as an HTML page in the Snakemake report (what `facemodes info` says of them)."""

from __future__ import annotations

import csv

from .atomic import replacing
from .format import Description, Format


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


# ---------------------------------------------------------------- the tables without a module of their own

SAMPLE_SHEET_COLUMNS = ("actor", "expression", "take", "left", "right")  # tab-separated, one row per image pair
ACCURACY_COLUMNS = ("quantity", "where", "n", "rms_mm", "max_mm")  # facemodes.report.accuracy.accuracy's rows
RECOGNITION_COMMENT = "leave-one-take-out accuracy"  # the confusion matrix's comment line


def _describe_sample_sheet(path) -> Description:
    with open(path, newline="") as f:
        sheet = list(csv.DictReader(f, delimiter="\t"))
    actors = list(dict.fromkeys(r["actor"] for r in sheet))
    takes = [r for r in sheet if r["expression"] != "neutral"]
    return [f"{len(actors)} actors ({', '.join(actors)}), {len(takes)} takes of "
            f"{len({r['expression'] for r in takes})} expressions; image paths relative to the dataset"], {}


def _describe_accuracy(path) -> Description:
    return [f"{r[0]}, {r[1]}: RMS {float(r[3]):.4f} mm, max {float(r[4]):.3f} mm" for r in read_table(path)[1:]], {}


def _describe_recognition(path) -> Description:
    with open(path, newline="") as f:
        first = f.readline().strip()
    rows = read_table(path)
    return [first.lstrip("# "), f"{len(rows) - 1} expressions, true (rows) against predicted (columns)"], {}


def _is_table_page(path) -> bool:
    from .viewer import GLB_ELEMENT  # the avatar's viewer page

    # facemodes.report.figures.csv_table_html's page: one table, and no embedded avatar
    with open(path, encoding="utf-8", errors="replace") as f:
        text = f.read()
    return "<thead>" in text and GLB_ELEMENT not in text


def _describe_table_page(path) -> Description:
    import html
    import re

    with open(path, encoding="utf-8") as f:
        text = f.read()
    title = re.search(r"<title>(.*?)</title>", text, re.S)
    head = re.findall(r"<th>(.*?)</th>", text, re.S)
    return [f"title {html.unescape(title.group(1)) if title else ''!r}: {text.count('<tr>') - 1} rows of "
            f"{', '.join(html.unescape(h) for h in head)} (numbers to 4 digits; the CSV beside it keeps them whole)"
            ], {}


FORMATS = (Format("sample-sheet", "sample sheet", _describe_sample_sheet, first_line="\t".join(SAMPLE_SHEET_COLUMNS)),
           Format("accuracy-table", "accuracy against the phantom's truth", _describe_accuracy,
                  first_line=",".join(ACCURACY_COLUMNS)),
           Format("recognition-table", "recognition (confusion matrix)", _describe_recognition,
                  first_line=f"# {RECOGNITION_COMMENT}"),
           Format("table-page", "table page (HTML, for the Snakemake report)", _describe_table_page,
                  suffixes=(".html",), test=_is_table_page))
