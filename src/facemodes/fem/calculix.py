"""CalculiX (ccx) as an alternative modal solver and as an export format.

Units throughout: mm, tonne, s, N, MPa (= N/mm^2), density in t/mm^3, so
ccx's eigenfrequencies come out in Hz and its mass-normalised shapes in
mm/sqrt(t).

Facts this module relies on (measured with ccx 2.20):

* ccx expands shell elements into solids (S3 -> C3D6 wedges, S6 -> C3D15).
  Linear S3 wedges lock in bending (far too stiff on a clamped plate), quadratic
  S6 agrees with Leissa's clamped-plate frequencies (tests/test_calculix.py),
  hence S6 is the default.  S6 needs one
  midside node per edge; these are added here and shared between the two
  faces of an edge.
* With ``*NODE FILE, OUTPUT=2D`` ccx maps the results back onto the shell's
  own nodes; only translations are written (no rotations).  Shapes are
  mass-normalised over the expanded solid (ccx prints U^T*M*U=1).
* Boundary conditions on an expanded shell: DOFs 1-3 alone hold the
  mid-surface only, i.e. a hinge (a "pinned" square plate gives the simply
  supported value); adding rotations 4-6 makes ccx build a rigid knot
  through the thickness, i.e. a clamp.
* A free shell's rigid-body modes come out near 0 Hz; a slightly negative
  eigenvalue is listed with 0 in the cycles/time column.
* An expanded shell folds where the face curves more tightly than half its thickness: a 50 mm expansion of a
  measured face stops ccx with "nonpositive jacobian" errors; ccx's own *NO ANALYSIS step finds them without
  solving (:func:`folded_elements`).  ccx 2.20 also has an unexpanded triangle, US3 (a user element: CS-DSG Reissner-Mindlin
  plate with an ANDES membrane), which never folds but has transverse shear, which facemodes' Kirchhoff shell has
  not: on a thick shell its frequencies are lower and its shapes differ (`python bench/calculix.py`).
* ccx uses 1 thread unless OMP_NUM_THREADS / CCX_NPROC_* say otherwise.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import time

import numpy as np

from ..config import default
from ..io import deck as deck_file
from ..io.deck import number

__all__ = [
    "CalculixError",
    "DEFAULT_MATERIAL",
    "write_deck",
    "run_ccx",
    "parse_dat_frequencies",
    "parse_frd_displacements",
    "ccx_version",
    "solve",
    "edge_midside_table",
    "folded_elements",
    "deck_element",
]

# Structural steel in mm / t / s / MPa.
DEFAULT_MATERIAL = {"E": default("material.E_mpa"), "nu": default("material.nu"), "rho": default("material.rho_t_per_mm3")}

# DOFs ccx fixes per boundary kind.  On an expanded shell, fixing 1-3 of a
# shell node holds only its mid-surface point (a hinge line); fixing the
# rotations 4-6 as well makes ccx tie the expanded nodes to the shell node
# as a rigid "knot", which is what clamps the edge.
_BOUNDARY_DOFS = {"clamped": (1, 6), "pinned": (1, 3), "free": None}
_ELEMENTS = ("S6", "S3", "US3")
_EXPANDED = ("S6", "S3")  # ccx expands these into solids; US3 stays a shell


class CalculixError(RuntimeError):
    """ccx is missing, failed, or wrote output this module cannot read."""


# --------------------------------------------------------------------------
# small helpers


def _check_mesh(vertices, faces, thickness):
    from ..io.mesh import check_surface

    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    if f.ndim == 2 and not np.issubdtype(f.dtype, np.integer) and not np.all(f == np.round(f)):
        raise ValueError("faces must hold integer vertex indices")
    f = f.astype(np.int64)
    # The package's one set of surface checks (ccx also writes no results for nodes outside every element).
    check_surface(v, f, name="CalculiX deck")
    t = np.asarray(thickness, dtype=float)
    if t.ndim == 0:
        t = np.full(len(f), float(t))
    if t.shape != (len(f),):
        raise ValueError(f"thickness must be (m,) = ({len(f)},), got {t.shape}")
    if not np.all(np.isfinite(t) & (t > 0)):
        raise ValueError("thickness must be finite and > 0 mm")
    return v, f, t


def edge_midside_table(faces):
    """Unique edges of a triangle mesh and each face's edge indices.

    Returns ``(edges, face_edges)``: ``edges`` (e, 2) 0-based vertex pairs in
    order of first appearance (faces in order, edges 01, 12, 20), sorted
    within the pair; ``face_edges`` (m, 3) the edge index of each face's
    edges 01, 12, 20.  Deterministic for a given ``faces``.
    """
    f = np.asarray(faces, dtype=np.int64)
    pairs = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)
    pairs = np.sort(pairs.reshape(-1, 2), axis=1)
    _, first, inverse = np.unique(pairs, axis=0, return_index=True,
                                  return_inverse=True)
    inverse = inverse.reshape(-1)
    # Renumber unique edges by first appearance rather than lexical order.
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    edges = pairs[first[order]]
    face_edges = rank[inverse].reshape(-1, 3)
    return edges, face_edges


def _fixed_midside(edges, face_edges, fixed_mask):
    # A midside node is on the supported border when both its corners are
    # fixed AND the edge is a mesh border edge (one face).  The second test
    # keeps e.g. a corner triangle's interior diagonal between two border
    # nodes free.
    uses = np.bincount(face_edges.reshape(-1), minlength=len(edges))
    both = fixed_mask[edges[:, 0]] & fixed_mask[edges[:, 1]]
    return np.flatnonzero(both & (uses == 1))


def folded_elements(vertices, faces, thickness, element="S6", bending_factor=1.0, ccx="ccx",
                    timeout_s=600) -> np.ndarray | None:
    """The elements (0-based) that ccx's expansion of the shell into a solid turns inside out, by ccx's own check;
    None when ccx is not on PATH.

    ccx offsets every node along its normal by half the thickness to each side (one normal per group of elements
    within 20 degrees and of one thickness); where the face curves too tightly for that, ccx stops on "nonpositive
    jacobian determinant in element N".  Its *NO ANALYSIS step builds the same solid and reports the same elements
    without solving anything (a few seconds on a 3,000-node face)."""
    exe = _resolve_ccx(ccx)
    if exe is None:
        return None
    with tempfile.TemporaryDirectory(prefix="facemodes-ccx-check-") as folder:
        deck = os.path.join(folder, "check.inp")
        write_deck(deck, vertices, faces, thickness, [], boundary="free", element=element,
                   bending_factor=bending_factor, step="check")
        try:
            proc = subprocess.run([exe, "-i", "check"], cwd=folder, capture_output=True, text=True,
                                  timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise CalculixError(f"ccx's check of the shell's expansion timed out after {timeout_s} s") from None
    out = (proc.stdout or "") + (proc.stderr or "")
    folded = [int(n) - 1 for n in re.findall(r"nonpositive jacobian\s+determinant in element\s+(\d+)", out)]
    # *NO ANALYSIS ends with a nonzero exit code even when all is well: what counts is that it reached the
    # elements and said nothing else was wrong.
    other = out.count("*ERROR") - len(folded)
    if other > 0 or "stiffness/mass contributions" not in out:
        raise CalculixError(f"ccx's check of the shell's expansion failed (exit code {proc.returncode}); output "
                            f"tail:\n{_tail(out)}")
    return np.array(sorted(set(folded)), dtype=np.int64)


def deck_element(vertices, faces, thickness, element="auto", bending_factor=1.0, ccx="ccx") -> tuple[str, str]:
    """The ccx element for this shell, and why: the configured one, or for "auto" S6 where ccx expands it into a
    solid without folding and US3 (unexpanded) where it would fold.  Raises CalculixError when S6 or S3 is asked
    for by name and folds.  Without ccx on PATH nothing can be checked: auto is then S6, and the reason says so."""
    element = str(element).upper()
    if element == "US3":
        return element, "configured"
    if element not in _EXPANDED + ("AUTO",):
        raise ValueError(f"element must be auto or one of {_ELEMENTS}, got {element!r}")
    expanded = "S6" if element == "AUTO" else element
    folded = folded_elements(vertices, faces, thickness, expanded, bending_factor, ccx)
    if folded is None:
        return expanded, "ccx not on PATH, so its expansion into a solid was not checked"
    if not len(folded):
        return expanded, "ccx expands it into a solid without a nonpositive jacobian"
    t = np.broadcast_to(np.asarray(thickness, float), (len(faces),)) * np.sqrt(float(bending_factor))
    why = (f"a {float(np.max(t)):.3g} mm shell expanded into a solid by ccx ({expanded}) folds on {len(folded)} of "
           f"{len(t)} elements (the face curves too tightly for the thickness)")
    if element == "AUTO":
        return "US3", why
    raise CalculixError(f"{why}: ccx would stop on nonpositive jacobians; use element US3 (unexpanded, "
                        "modes.calculix_element) or the scipy solver")


# --------------------------------------------------------------------------
# deck


def _deck_inputs(vertices, faces, thickness, fixed_nodes, boundary, material, n_modes, element, bending_factor,
                 stiffness_factor, step):
    """write_deck's arguments checked: (v, f, t, factor per face, fixed nodes, their kinds, element, material,
    the square root of the bending factor); t and the material already carry the bending factor."""
    v, f, t = _check_mesh(vertices, faces, thickness)
    factor = np.asarray(stiffness_factor, dtype=float)
    if factor.ndim == 0:
        factor = np.full(len(f), float(factor))
    if factor.shape != (len(f),) or not np.all(np.isfinite(factor) & (factor > 0)):
        raise ValueError("stiffness_factor must be one number or one per face,"
                         " finite and > 0")
    fixed_in = np.asarray(fixed_nodes, dtype=np.int64).reshape(-1)
    kinds_in = np.broadcast_to(np.asarray(boundary, dtype=object),
                               fixed_in.shape)
    bad = set(kinds_in.tolist()) - set(_BOUNDARY_DOFS)
    if bad or (np.ndim(boundary) == 0 and boundary not in _BOUNDARY_DOFS):
        raise ValueError(
            f"boundary must be one of {tuple(_BOUNDARY_DOFS)}, got "
            f"{boundary if np.ndim(boundary) == 0 else sorted(bad)[0]!r}")
    if np.ndim(bending_factor) != 0 or not float(bending_factor) > 0:
        raise ValueError("bending_factor must be one number > 0 for a deck")
    element = str(element).upper()
    if element not in _ELEMENTS:
        raise ValueError(f"element must be one of {_ELEMENTS}, got {element!r}")
    if step not in ("frequency", "check"):
        raise ValueError(f"step must be frequency or check, got {step!r}")
    root = float(np.sqrt(float(bending_factor)))
    if int(n_modes) < 1:
        raise ValueError("n_modes must be >= 1")
    mat = dict(DEFAULT_MATERIAL)
    if material:
        unknown = set(material) - set(mat)
        if unknown:
            raise ValueError(f"unknown material keys {sorted(unknown)}")
        mat.update({k: float(x) for k, x in material.items()})
    mat["E"] /= root
    mat["rho"] /= root
    if fixed_in.size and (fixed_in.min() < 0 or fixed_in.max() >= len(v)):
        raise ValueError("fixed_nodes index a vertex out of range")
    return v, f, t * root, factor, fixed_in, kinds_in, element, mat, root


def _deck_nodes(v, f, element, strength):
    """The deck's nodes (corners, then S6 midside nodes), its connectivity (1-based), the midside edges, and the
    fixed nodes (1-based) with their strength (2 clamped, 1 pinned; a midside node the weaker of its corners')."""
    n = len(v)
    if element == "S6":
        edges, face_edges = edge_midside_table(f)
        mid_xyz = 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])  # straight edges
        # S6 connectivity: corners 1-3, then midside of 12, 23, 31.
        conn = np.hstack([f + 1, face_edges + n + 1])
        fixed_mid = _fixed_midside(edges, face_edges, strength > 0)
        mid_strength = np.minimum(strength[edges[fixed_mid, 0]],
                                  strength[edges[fixed_mid, 1]])
    else:
        edges = np.zeros((0, 2), dtype=np.int64)
        mid_xyz = np.zeros((0, 3))
        conn = f + 1
        fixed_mid = np.zeros(0, dtype=np.int64)
        mid_strength = np.zeros(0, dtype=np.int64)
    fixed = np.flatnonzero(strength > 0)
    fixed_ids = np.concatenate([fixed + 1, fixed_mid + n + 1])
    fixed_strength = np.concatenate([strength[fixed], mid_strength])
    return np.vstack([v, mid_xyz]), conn, edges, fixed_ids, fixed_strength


def _deck_sections(t, factor):
    """One material per distinct factor on E (MAT1, MAT2, ...), one element set and section per distinct
    (thickness, material) pair: (material names, their factors, {set: thickness}, set index per face,
    {set: material})."""
    factor_values, material_of_face = np.unique(factor, return_inverse=True)
    mat_names = [f"MAT{k + 1}" for k in range(len(factor_values))]
    pairs, set_of_face = np.unique(
        np.column_stack([t, material_of_face.astype(float)]), axis=0,
        return_inverse=True)
    sets = {f"T{k + 1}": float(p[0]) for k, p in enumerate(pairs)}
    set_material = {f"T{k + 1}": mat_names[int(p[1])]
                    for k, p in enumerate(pairs)}
    return mat_names, factor_values, sets, set_of_face.reshape(-1), set_material


def _node_sets(boundary, kinds_in, fixed_ids, fixed_strength):
    """One node set per kind of fixed node ({name: (1-based ids, DOF range)}; a single kind keeps the set name
    NFIXED) and the border's label for the deck's header."""
    single = np.ndim(boundary) == 0
    node_sets = {}
    for kind, r in (("clamped", 2), ("pinned", 1)):
        ids = fixed_ids[fixed_strength == r]
        if len(ids):
            node_sets["NFIXED" if single else f"N{kind.upper()}"] = (
                ids, _BOUNDARY_DOFS[kind])
    label = boundary if single else "mixed (" + ", ".join(
        f"{int((kinds_in == k).sum())} {k}" for k in _BOUNDARY_DOFS) + ")"
    return node_sets, label


def write_deck(path, vertices, faces, thickness, fixed_nodes,
               boundary="clamped", material=None, n_modes=20, element="S6",
               bending_factor=1.0, stiffness_factor=1.0, step="frequency", note=None):
    """Write a ccx ``*FREQUENCY`` deck for a triangle shell.

    vertices (n, 3) mm; faces (m, 3) 0-based; thickness (m,) mm per face (a
    scalar is broadcast); fixed_nodes: 0-based vertex indices on the border.
    boundary: "clamped" (DOFs 1-6), "pinned" (translations 1-3 only) or
    "free".  For S6 the midside nodes of border edges (both corners fixed,
    edge used by one face) get the same constraint.  material: dict(E=MPa,
    nu, rho=t/mm^3), default steel.  element: "S6" (default), "S3" or "US3"
    (ccx's unexpanded shell; :func:`deck_element` chooses).  step: "frequency",
    or "check" (*NO ANALYSIS: ccx builds the model and stops).  note: a line
    for the deck's header (why this element).
    boundary may also be one name per entry of fixed_nodes (a mixed border):
    one node set per kind (NCLAMPED, NPINNED; free nodes get none), a midside
    node the weaker condition of its two corners.
    bending_factor (a scalar) scales the bending stiffness alone.  ccx has no
    such factor, so the deck writes the equivalent homogeneous section:
    thickness h sqrt(f), E / sqrt(f), density / sqrt(f) keep the membrane
    stiffness E h, the mass per area rho h and give f times the bending
    stiffness E h^3 / 12.
    stiffness_factor (scalar or one per face) multiplies E alone: one
    material per distinct factor (MAT1, MAT2, ... of E times it, the same
    density), and one element set and shell section per distinct pair of
    thickness and material.

    Node numbers: corners 1..n in input order, then S6 midside nodes
    n+1..n+e in order of ``midside_edges``.  Element numbers 1..m in face
    order.  Same input -> byte-identical deck.

    Returns dict(n_nodes, n_corner_nodes, n_midside_nodes, n_elements,
    element, midside_edges (e, 2) 0-based corner pairs of node n+1+i,
    thickness_sets {elset name: thickness mm}, materials {elset name:
    material name}, material_E {material name: E MPa}, n_fixed_nodes, path).
    """
    v, f, t, factor, fixed_in, kinds_in, element, mat, root = _deck_inputs(
        vertices, faces, thickness, fixed_nodes, boundary, material, n_modes, element, bending_factor,
        stiffness_factor, step)
    n_modes = int(n_modes)
    n, m = len(v), len(f)
    # Per corner node: 2 clamped, 1 pinned, 0 free (or not on the list).
    strength = np.zeros(n, dtype=np.int64)
    rank = {"free": 0, "pinned": 1, "clamped": 2}
    strength[fixed_in] = [rank[k] for k in kinds_in]
    xyz, conn, edges, fixed_ids, fixed_strength = _deck_nodes(v, f, element, strength)
    node_sets, label = _node_sets(boundary, kinds_in, fixed_ids, fixed_strength)
    mat_names, factor_values, sets, set_of_face, set_material = _deck_sections(t, factor)

    comments = [
        "CalculiX deck written by facemodes.fem.calculix.write_deck",
        "units: mm, tonne, s, N, MPa (N/mm^2); density t/mm^3; eigenfrequencies in Hz",
        f"{len(xyz)} nodes ({n} corners 1..{n}, {len(edges)} midside after), {m} {element} elements, "
        f"{len(sets)} section(s), {len(mat_names)} material(s)",
        *([f"element {element}: {note}"] if note else []),
        *(["US3 is ccx's unexpanded shell (Reissner-Mindlin plate, ANDES membrane): it has transverse shear,",
           "facemodes' Kirchhoff shell has not, so on a thick shell its frequencies are lower"]
          if element == "US3" else []),
        f"boundary: {label} on {len(fixed_ids)} nodes",
        *([f"bending factor {number(bending_factor)}: section thickness times its square root, E and density "
           "divided by it"] if root != 1.0 else []),
    ]
    material_E = {name: float(number(mat["E"] * fv)) for name, fv in zip(mat_names, factor_values)}  # as written
    deck_file.write_deck(path, deck_file.Deck(
        comments, xyz, element, conn, {name: np.flatnonzero(set_of_face == k) + 1 for k, name in enumerate(sets)},
        node_sets, {name: (E, mat["nu"], mat["rho"]) for name, E in material_E.items()},
        {name: (set_material[name], tv) for name, tv in sets.items()}, n_modes if step == "frequency" else None))
    return {
        "path": os.fspath(path),
        "n_nodes": len(xyz),
        "n_corner_nodes": n,
        "n_midside_nodes": len(edges),
        "n_elements": m,
        "element": element,
        "midside_edges": edges,
        "thickness_sets": sets,
        "materials": set_material,
        "material_E": material_E,
        "n_fixed_nodes": len(fixed_ids),
    }


# --------------------------------------------------------------------------
# running ccx


def _tail(text: str, n_lines: int = 20) -> str:
    lines = (text or "").rstrip().splitlines()
    return "\n".join(lines[-n_lines:])


def _resolve_ccx(ccx: str) -> str | None:
    return shutil.which(ccx)


def run_ccx(deck_path, ccx="ccx", timeout_s=None, threads=None):
    """Run ccx on ``deck_path`` (.inp) in the deck's folder.

    threads: if given, sets OMP_NUM_THREADS and ccx's CCX_NPROC_* variables
    for this run (otherwise the environment is passed through).  Returns
    dict(process=CompletedProcess, dat, frd, sta paths, wall_time_s).
    Raises CalculixError naming the deck and quoting the tail of ccx's
    output if ccx is missing, times out, fails or writes no results.
    """
    deck_path = os.path.abspath(os.fspath(deck_path))
    if not deck_path.endswith(".inp"):
        raise ValueError(f"deck must be an .inp file: {deck_path}")
    if not os.path.isfile(deck_path):
        raise CalculixError(f"deck not found: {deck_path}")
    exe = _resolve_ccx(ccx)
    if exe is None:
        raise CalculixError(
            f"CalculiX executable {ccx!r} not found on PATH; cannot run "
            f"{deck_path} (Debian: apt-get install calculix-ccx)")
    folder, name = os.path.split(deck_path)
    job = name[:-4]
    env = dict(os.environ)
    if threads is not None:
        k = str(max(1, int(threads)))
        for var in ("OMP_NUM_THREADS", "CCX_NPROC_EQUATION_SOLVER",
                    "CCX_NPROC_STIFFNESS", "CCX_NPROC_RESULTS"):
            env[var] = k
    paths = {ext: os.path.join(folder, job + "." + ext)
             for ext in ("dat", "frd", "sta")}
    # Stale results from an earlier run must not pass for this one.
    for p in paths.values():
        if os.path.exists(p):
            os.unlink(p)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([exe, "-i", job], cwd=folder, env=env,
                              capture_output=True, text=True,
                              timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout or ""
        if isinstance(out, bytes):
            out = out.decode(errors="replace")
        raise CalculixError(
            f"ccx timed out after {timeout_s} s on {deck_path}; output "
            f"tail:\n{_tail(out)}") from None
    wall = time.perf_counter() - t0
    out = (proc.stdout or "") + (proc.stderr or "")
    # ccx 2.20 can exit 0 after an *ERROR, so look at the text as well.
    failed = (proc.returncode != 0 or "*ERROR" in out
              or not os.path.isfile(paths["dat"])
              or not os.path.isfile(paths["frd"]))
    if failed:
        raise CalculixError(
            f"ccx failed on {deck_path} (exit code {proc.returncode}); "
            f"output tail:\n{_tail(out)}")
    return {"process": proc, **paths, "wall_time_s": wall}


def ccx_version(ccx="ccx") -> str | None:
    """ccx's version number as text (e.g. "2.20"), None if not runnable."""
    exe = _resolve_ccx(ccx)
    if exe is None:
        return None
    try:
        proc = subprocess.run([exe, "-v"], capture_output=True, text=True,
                              timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    m = re.search(r"Version\s+(\S+)", proc.stdout + proc.stderr)
    return m.group(1) if m else None


# --------------------------------------------------------------------------
# result files


def parse_dat_frequencies(dat_path) -> np.ndarray:
    """Eigenfrequencies in Hz (ascending) from a ccx .dat file.

    Reads the "E I G E N V A L U E   O U T P U T" table (columns: mode no,
    eigenvalue, rad/time, cycles/time, ...), taking the cycles/time column.
    Tables from several *FREQUENCY steps are concatenated.
    """
    return np.sort(_dat_frequencies_in_file_order(dat_path))


def _dat_frequencies_in_file_order(dat_path) -> np.ndarray:
    # Same order as the .frd DISP blocks, which solve() needs to pair them.
    with open(dat_path, encoding="ascii", errors="replace") as fh:
        lines = fh.read().splitlines()
    freqs = []
    i = 0
    while i < len(lines):
        if "E I G E N V A L U E   O U T P U T" not in lines[i]:
            i += 1
            continue
        i += 1
        started = False
        while i < len(lines):
            parts = lines[i].split()
            row = None
            if len(parts) >= 4 and parts[0].isdigit():
                try:
                    row = [float(p) for p in parts[1:4]]
                except ValueError:
                    row = None
            if row is not None:
                started = True
                freqs.append(row[2])
            elif started and (parts or i + 1 >= len(lines)):
                break  # first non-row line after the rows: table done
            i += 1
    if not freqs:
        raise CalculixError(f"no eigenvalue table found in {dat_path}")
    return np.asarray(freqs, dtype=float)


def _frd_floats(line: str, start: int, count: int, width: int = 12):
    # .frd fields are fixed width and may run together ("-1.2E-01-4.5E+00"):
    # slice by column, never split on whitespace.
    return [float(line[start + k * width:start + (k + 1) * width])
            for k in range(count)]


def parse_frd_displacements(frd_path, n_nodes) -> np.ndarray:
    """Mode shapes (k, n_nodes, 3) from the DISP blocks of a ccx .frd file.

    Nodes 1..n_nodes (the input vertices, in input order) are returned; any
    further nodes (S6 midside nodes) are dropped.  Values as ccx writes them
    (mass-normalised, mm/sqrt(t)).  Raises if a requested node is missing.
    """
    n_nodes = int(n_nodes)
    with open(frd_path, encoding="ascii", errors="replace") as fh:
        lines = fh.read().splitlines()
    shapes = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if not (line.startswith(" -4") and line[3:].split()[:1] == ["DISP"]):
            i += 1
            continue
        block = np.full((n_nodes, 3), np.nan)
        seen = np.zeros(n_nodes, dtype=bool)
        i += 1
        while i < len(lines) and not lines[i].startswith(" -3"):
            rec = lines[i]
            if rec.startswith(" -1"):
                # " -1" + node I10 + values E12.5 (long ascii format).
                node = int(rec[3:13])
                if 1 <= node <= n_nodes:
                    block[node - 1] = _frd_floats(rec, 13, 3)
                    seen[node - 1] = True
            i += 1
        if not seen.all():
            missing = np.flatnonzero(~seen)[:5] + 1
            raise CalculixError(
                f"{frd_path}: DISP block {len(shapes) + 1} lacks nodes "
                f"{missing.tolist()} (of 1..{n_nodes})")
        shapes.append(block)
    if not shapes:
        raise CalculixError(f"no DISP blocks found in {frd_path}")
    return np.stack(shapes)


# --------------------------------------------------------------------------
# one call


def solve(vertices, faces, thickness, fixed_nodes, boundary="clamped",
          material=None, n_modes=20, element="S6", workdir=None, keep=False,
          threads=None, ccx="ccx", timeout_s=None, bending_factor=1.0,
          stiffness_factor=1.0):
    """Natural modes of the shell by ccx.

    Writes ``facemodes.inp`` into ``workdir`` (a fresh temporary folder if
    None; that folder is removed afterwards unless keep=True), runs ccx and
    reads the results.  Returns dict(frequency_hz (k,), shapes (k, n, 3)
    translations at the input vertices, mass-normalised as ccx gives them,
    solver_version, wall_time_s (ccx run), deck (path, None if removed),
    deck_info (write_deck's dict)).
    """
    own_dir = workdir is None
    folder = tempfile.mkdtemp(prefix="facemodes-ccx-") if own_dir else \
        os.fspath(workdir)
    os.makedirs(folder, exist_ok=True)
    deck = os.path.join(folder, "facemodes.inp")
    try:
        info = write_deck(deck, vertices, faces, thickness, fixed_nodes,
                          boundary=boundary, material=material,
                          n_modes=n_modes, element=element,
                          bending_factor=bending_factor,
                          stiffness_factor=stiffness_factor)
        run = run_ccx(deck, ccx=ccx, timeout_s=timeout_s, threads=threads)
        freq = _dat_frequencies_in_file_order(run["dat"])
        shapes = parse_frd_displacements(run["frd"], info["n_corner_nodes"])
        if len(shapes) != len(freq):
            raise CalculixError(
                f"{deck}: {len(freq)} eigenvalues in .dat but "
                f"{len(shapes)} shapes in .frd")
        order = np.argsort(freq, kind="stable")  # ccx writes them ascending
        freq, shapes = freq[order], shapes[order]
        version = ccx_version(ccx)
    finally:
        if own_dir and not keep:
            shutil.rmtree(folder, ignore_errors=True)
    return {
        "frequency_hz": freq,
        "shapes": shapes,
        "solver_version": f"CalculiX ccx {version}" if version else "CalculiX ccx",
        "wall_time_s": run["wall_time_s"],
        "deck": deck if (keep or not own_dir) else None,
        "deck_info": info,
    }
