"""The CalculiX deck, ACTOR.inp: the shell model as ccx's input (written by facemodes.fem.calculix.write_deck; its
use in docs/modal-basis.md). Here: recognising one and what `facemodes info` says of it, from its header comments
and its *NODE and *ELEMENT blocks."""

from __future__ import annotations

from pathlib import Path

from .format import Description, Format

FIRST_LINE = "** CalculiX deck written by facemodes"


def read_deck_summary(path) -> dict:
    """A deck's header comments (without '** ') and its counts: nodes, elements by type, node sets, materials and
    the number of modes *FREQUENCY asks for (None: another step)."""
    header, counts, block, modes = [], {"nodes": 0, "elements": {}, "nsets": [], "materials": []}, None, None
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError as exc:
        raise ValueError(f"{path}: not readable ({exc.strerror or exc})") from None
    for i, line in enumerate(lines):
        if line.startswith("**"):
            if block is None:
                header.append(line[2:].strip())
            continue
        if line.startswith("*"):
            words = [w.strip() for w in line[1:].split(",")]
            block = words[0].upper()
            options = dict(w.split("=", 1) for w in words[1:] if "=" in w)
            if block == "ELEMENT":
                block = f"ELEMENT {options.get('TYPE', '?')}"
            elif block == "NSET":
                counts["nsets"].append(options.get("NSET", "?"))
            elif block == "MATERIAL":
                counts["materials"].append(options.get("NAME", "?"))
            elif block == "FREQUENCY" and i + 1 < len(lines):
                modes = int(lines[i + 1].split(",")[0])
            continue
        if not line.strip():
            continue
        if block == "NODE":
            counts["nodes"] += 1
        elif block and block.startswith("ELEMENT "):
            kind = block.split(" ", 1)[1]
            counts["elements"][kind] = counts["elements"].get(kind, 0) + 1
    return {"header": header, "modes": modes, **counts}


# ---------------------------------------------------------------- what `facemodes info` says of it


def _describe_deck(path) -> Description:
    deck = read_deck_summary(path)
    elements = ", ".join(f"{n} {kind}" for kind, n in deck["elements"].items()) or "no elements"
    step = f"*FREQUENCY, {deck['modes']} modes" if deck["modes"] is not None else "no *FREQUENCY step"
    return [f"{deck['nodes']} nodes, {elements} elements; {step}",
            f"node sets: {', '.join(deck['nsets']) or 'none'}; materials: {', '.join(deck['materials']) or 'none'}",
            *deck["header"][1:]], {"written_by": deck["header"][0] if deck["header"] else ""}


def _is_deck(path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline().startswith(FIRST_LINE)


FORMATS = (Format("calculix-deck", "CalculiX deck (ccx input)", _describe_deck, suffixes=(".inp",), test=_is_deck),)
