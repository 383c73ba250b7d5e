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
    """Every row of a table, the header first, `#` comment lines skipped; ValueError naming the file when it is no
    text table (the csv module's own error is no ValueError, and names no file)."""
    with open(path, newline="") as f:
        return _rows(path, csv.reader(line for line in f if not line.startswith("#")))


def _rows(path, reader) -> list:
    try:
        return list(reader)
    except (csv.Error, UnicodeDecodeError) as exc:  # a field past csv's size limit, a broken quote, not text
        raise ValueError(f"{path}: not a readable table ({exc})") from None


def write_table_page(csv_path, html_path, title: str, caption: str = "") -> None:
    """A CSV table (header row first) as a self-contained HTML page, which the Snakemake report shows inline
    (it only offers a CSV for download). Numbers are right-aligned and shown to 4 significant digits; the CSV
    keeps the full values. Atomic."""
    import html

    rows = read_table(csv_path)
    if not rows:
        raise ValueError(f"{csv_path}: an empty table")

    def cell(value: str, tag: str) -> str:
        try:
            number = float(value)
        except ValueError:
            return f"<{tag}>{html.escape(value)}</{tag}>"
        shown = value if value.lstrip("-").isdigit() else f"{number:.4g}"
        return f'<{tag} class="num">{html.escape(shown)}</{tag}>'

    head = "".join(f"<th>{html.escape(h)}</th>" for h in rows[0])
    body = "\n".join("<tr>" + "".join(cell(v, "td") for v in r) + "</tr>" for r in rows[1:])
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 1em; }}
table {{ border-collapse: collapse; }}
th, td {{ border: 1px solid #bbb; padding: 0.25em 0.6em; }}
th {{ background: #eee; }}
td.num {{ text-align: right; font-variant-numeric: tabular-nums; }}
</style></head>
<body><h3>{html.escape(title)}</h3>
<table>
<thead><tr>{head}</tr></thead>
<tbody>
{body}
</tbody>
</table>
<p>{html.escape(caption)}</p>
</body></html>
"""
    with replacing(html_path) as tmp:
        tmp.write_text(page)


# ---------------------------------------------------------------- the tables without a module of their own

SAMPLE_SHEET_COLUMNS = ("actor", "expression", "take", "left", "right")  # tab-separated, one row per image pair
ACCURACY_COLUMNS = ("quantity", "where", "n", "rms_mm", "max_mm")  # facemodes.report.accuracy.accuracy's rows
RECOGNITION_COMMENT = "leave-one-take-out accuracy"  # the confusion matrix's comment line
POPULATION_RECOGNITION_COMMENT = "leave-one-actor-out accuracy"  # the population's
SPREAD_COLUMNS = ["expression", "actors", "takes", "between_actor", "within_actor", "person_share"]


def _describe_sample_sheet(path) -> Description:
    with open(path, newline="") as f:
        sheet = _rows(path, csv.DictReader(f, delimiter="\t"))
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


def _describe_spread(path) -> Description:
    rows = read_table(path)[1:]
    return [f"{len(rows)} expressions: how much of each one's spread is the person (between actors) and how much the "
            "take (within)"] + [f"{r[0]}: {100 * float(r[5]):.0f} % the person ({r[1]} actors, {r[2]} takes)"
                                for r in rows], {}


def _is_table_page(path) -> bool:
    from .viewer import GLB_ELEMENT  # the avatar's viewer page

    # write_table_page's page: one table, and no embedded avatar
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
           Format("population-recognition-table", "leave-one-actor-out recognition (confusion matrix)",
                  _describe_recognition, first_line=f"# {POPULATION_RECOGNITION_COMMENT}"),
           Format("spread-table", "between- and within-actor spread per expression", _describe_spread,
                  first_line="# spread"),
           Format("table-page", "table page (HTML, for the Snakemake report)", _describe_table_page,
                  suffixes=(".html",), test=_is_table_page))
