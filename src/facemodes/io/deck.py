"""The CalculiX deck, ACTOR.inp: a shell model as ccx's input, a *FREQUENCY step (or *NO ANALYSIS), results on the
shell nodes. Its writer (write_deck, of a Deck that facemodes.fem.calculix.write_deck builds from the model), its
summary and what `facemodes info` says of it; its use: docs/modal-basis.md. Units mm, tonne, s, N, MPa."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import replacing
from .format import Description, Format

FIRST_LINE = "** CalculiX deck written by facemodes"
PER_LINE = 16  # ccx reads at most 16 entries per *NSET/*ELSET data line


@dataclass
class Deck:
    """What a deck holds. Node and element numbers are 1-based, in array order."""

    comments: list[str]  # the header's lines (each written after "** "); the first says what wrote it
    nodes: np.ndarray  # (N, 3) mm
    element: str  # ccx's element type: S6, S3, or US3 (a user element, declared first)
    connectivity: np.ndarray  # (m, nodes per element) node numbers
    element_sets: dict  # {name: element numbers}
    node_sets: dict  # {name: (node numbers, (first DOF, last DOF) fixed)}
    materials: dict  # {name: (E MPa, nu, density t/mm^3)}
    sections: dict  # {element set: (material name, thickness mm)}: shell sections, US3's user sections
    n_modes: int | None = None  # the *FREQUENCY step's eigenmodes; None: *NO ANALYSIS (ccx checks the model)
    extra: dict = field(default_factory=dict)


def number(x) -> str:
    """A number as the deck writes it: ccx reads at most 20 characters per field ("*ERROR reading *NODE" on longer
    ones, such as repr(-5.720231550808323e-14)); 13 significant digits fit in 20 and are deterministic."""
    return format(float(x), ".13g")


def _id_lines(ids) -> list[str]:
    ids = [str(int(i)) for i in ids]
    return [", ".join(ids[k:k + PER_LINE]) + "," for k in range(0, len(ids), PER_LINE)]


def deck_text(deck: Deck) -> str:
    """The deck's text: the same deck gives the same bytes."""
    out = [f"** {line}" for line in deck.comments] + ["*NODE, NSET=NALL"]
    out += [f"{i + 1}, {number(x)}, {number(y)}, {number(z)}" for i, (x, y, z) in enumerate(deck.nodes)]
    if deck.element == "US3":  # a user element of ccx's: declared before use, its thickness a *USER SECTION constant
        out.append("*USER ELEMENT, TYPE=US3, INTEGRATION POINTS=3, MAXDOF=6, NODES=3")
    out.append(f"*ELEMENT, TYPE={deck.element}, ELSET=EALL")
    out += [f"{e + 1}, " + ", ".join(str(int(c)) for c in row) for e, row in enumerate(deck.connectivity)]
    for name, ids in deck.element_sets.items():
        out.append(f"*ELSET, ELSET={name}")
        out += _id_lines(ids)
    for name, (ids, _) in deck.node_sets.items():
        out.append(f"*NSET, NSET={name}")
        out += _id_lines(ids)
    for name, (E, nu, rho) in deck.materials.items():
        out += [f"*MATERIAL, NAME={name}", "*ELASTIC", f"{number(E)}, {number(nu)}", "*DENSITY", number(rho)]
    for name, (material, thickness) in deck.sections.items():
        # Default offset 0: the triangles are the mid-surface.
        out += [f"*USER SECTION, ELSET={name}, MATERIAL={material}, CONSTANTS=1" if deck.element == "US3"
                else f"*SHELL SECTION, ELSET={name}, MATERIAL={material}", number(thickness)]
    if deck.node_sets:
        out.append("*BOUNDARY")
        out += [f"{name}, {dofs[0]}, {dofs[1]}" for name, (_, dofs) in deck.node_sets.items()]
    out += ["*STEP",
            # The eigenvalue table goes to the .dat file on its own.
            *(["*FREQUENCY", str(deck.n_modes)] if deck.n_modes is not None else ["*NO ANALYSIS"]),
            # OUTPUT=2D: results on the shell nodes, not the expanded solid (US3 has no expansion).
            "*NODE FILE" if deck.element == "US3" else "*NODE FILE, OUTPUT=2D", "U", "*END STEP", ""]
    return "\n".join(out)


def write_deck(path, deck: Deck) -> None:
    """Write the deck atomically: ccx and readers never see a half-written one."""
    with replacing(path) as tmp:
        tmp.write_text(deck_text(deck), encoding="ascii", newline="\n")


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
