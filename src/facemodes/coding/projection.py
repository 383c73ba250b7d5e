"""Expression coding: projection on a modal basis, per-actor statistics, semantic modes, compression, recognition.

Conventions: a basis is `shapes` (k, n, 3) with the translational mass matrix M (3n x 3n, DOF order x0 y0 z0 ...);
a displacement field V is (n, 3) mm, flattened in the same order. The mass inner product is <a, b> = a^T M b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from ..io.coordinates import Projection
from ..io.displacements import take_expression
from ..io.statistics import ExpressionStatistics


# A take's gaps filled from other takes' coordinates (coordinate_prior): the prior's weight relative to the data
# term's mean diagonal, and the ridge on its covariance (normalised to trace k); and the strain-energy weight that
# codes the other takes before their statistics are taken, so that their own gaps do not widen the prior. Chosen
# on the phantom population's transfer (docs/population.md), which changes little between prior weights of 0.001
# and 0.1.
PRIOR_WEIGHT = 1e-2
PRIOR_RIDGE = 1e-3
PRIOR_ENERGY = 1e-2


@dataclass(frozen=True)
class CoordinatePrior:
    """A Gaussian prior on a take's coordinates, learned from other takes' coordinates."""

    mean: np.ndarray  # (k,)
    precision: np.ndarray  # (k, k): the inverse of their covariance, normalised to trace k and ridged
    weight: float  # relative to the mean diagonal of the data term's normal matrix


def coordinate_prior(coordinates, weight: float = PRIOR_WEIGHT, ridge: float = PRIOR_RIDGE) -> CoordinatePrior:
    """The prior of coordinates (takes, k): their mean and covariance. Projected with it (project(prior=)), a
    take's unmeasured nodes follow what the other takes did there, where the least-squares fit alone is free to
    swing."""
    c = np.asarray(coordinates, float)
    if c.ndim != 2 or len(c) < 2:
        raise ValueError(f"a coordinate prior needs the coordinates of two takes or more, not {len(c)}")
    covariance = np.atleast_2d(np.cov(c.T))
    covariance *= len(covariance) / max(np.trace(covariance), 1e-300)
    return CoordinatePrior(c.mean(axis=0), np.linalg.inv(covariance + ridge * np.eye(len(covariance))), weight)


def _flat(shapes: np.ndarray) -> np.ndarray:
    return shapes.reshape(len(shapes), -1).T  # (3n, k)


def gram(shapes: np.ndarray, M: sp.spmatrix) -> np.ndarray:
    """Q^T M Q over the translational DOFs (the identity for a translationally orthonormal basis)."""
    Q = _flat(shapes)
    G = Q.T @ (M @ Q)
    return (G + G.T) / 2


def _diagonal(M) -> np.ndarray | None:
    """The diagonal of M when M is diagonal (a lumped mass, the default), else None."""
    M = sp.csr_matrix(M)
    if M.nnz == M.shape[0] and np.array_equal(M.indices, np.arange(M.shape[0])):
        return M.diagonal()
    return None


def _mass_norm2(M, V, chunk=128):
    """Row-wise V M V^T for fields V (takes, 3n), in chunks of takes: with a diagonal M as squares times the
    diagonal (no (takes, 3n) product M V^T in memory)."""
    out = np.empty(len(V))
    d = _diagonal(M)
    buffer = np.empty((min(chunk, len(V)), V.shape[1])) if d is not None else None
    for start in range(0, len(V), chunk):
        block = V[start : start + chunk]
        if d is not None:
            squares = np.square(block, out=buffer[: len(block)])
            out[start : start + chunk] = squares @ d
        else:
            out[start : start + chunk] = np.einsum("ij,ij->i", block, (M @ block.T).T)
    return out


def project_files(modes_path, displacements_paths, tikhonov=0.0, method="least-squares", energy=0.0):
    """`facemodes project` and the workflow's project rule: a modes file and a list of displacements files of its
    mesh (each checked against it: node count, and the FE surface's checksum where the file records it), their
    takes projected (project; `energy` with the modes' frequencies). Returns (the Projection, the Displacements
    read, the modal basis)."""
    basis, d = read_basis_and_takes(modes_path, displacements_paths)
    p = project(basis.shapes, basis.mass_translational, d.displacement, d.valid, tikhonov=tikhonov, method=method,
                energy=energy, frequency_hz=basis.frequency_hz if energy else None)
    return p, d, basis


def read_basis_and_takes(modes_path, displacements_paths):
    """A modes file and displacements files of its mesh, each checked against it (node count, and the FE surface's
    checksum where the file records it): (the modal basis, the Displacements)."""
    from ..io.displacements import read_displacements_files
    from ..io.modes import read_modes

    basis = read_modes(modes_path)
    return basis, read_displacements_files(displacements_paths, n_vertices=len(basis.vertices),
                                           mesh_sha256=basis.provenance["mesh_sha256"],
                                           against=f"{modes_path}'s mesh")


def coordinates_kind(path) -> str:
    """What a coordinates output is, by its extension: the coordinates file (HDF5) or the per-take table (CSV)."""
    from pathlib import Path

    suffix = Path(path).suffix.lower()
    if suffix in (".h5", ".hdf5", ".hdf"):
        return "hdf5"
    if suffix == ".csv":
        return "csv"
    raise ValueError(f"{path}: write coordinates as .h5 (HDF5, every field) or .csv (one row per take), "
                     f"not {suffix or 'a name without an extension'}")


def project_file(modes_path, displacements_paths, out, config: dict, table=None, series=None):
    """`facemodes project` and the workflow's project rule: project_files with the configuration's coding
    settings, written to `out`: the coordinates file with the run's provenance (.h5) or the per-take table
    (.csv), the kind checked before any work; with `table`, the per-take table too (the population's
    coordinates); with `series`, a sequence take's coordinates as a time series (write_coordinate_series_csv; the
    displacements are its frames, with their times: facemodes transfer of a sequence take). Returns
    project_files' result."""
    import json

    from .. import config as cfg
    from ..io.coordinates import write_coordinate_series_csv, write_coordinates, write_coordinates_csv
    from ..io.provenance import provenance

    kind = coordinates_kind(out)
    p, d, basis = project_files(modes_path, displacements_paths, **cfg.arguments(config, "project"))
    if series is not None:
        if "frame_time_s" not in d.attrs:
            raise ValueError(f"{', '.join(str(x) for x in displacements_paths)}: not one sequence take's frames "
                             f"(no frame times: facemodes transfer of a sequence take file writes them); no "
                             f"time series for {series}")
        write_coordinate_series_csv(series, p, d.takes, json.loads(d.attrs["frame_time_s"]))
    if kind == "csv":
        write_coordinates_csv(out, p, d.takes)
    else:
        write_coordinates(out, p, d.takes, basis.frequency_hz,
                          provenance(config, modes_mesh_sha256=basis.provenance["mesh_sha256"],
                                     modes_file=str(modes_path),
                                     displacements_file=", ".join(str(x) for x in displacements_paths)))
    if table is not None:
        write_coordinates_csv(table, p, d.takes)
    return p, d, basis


def actor_summary(shapes, M, coordinates, takes, displacement, valid):
    """`facemodes statistics` and the workflow's statistics rule: an actor's expression statistics from its takes'
    coordinates (takes "EXPRESSION/TAKE"), its semantic basis from their displacement fields (semantic_modes), and
    the truncation error at up to 25 counts k from 1 to the natural basis' size, and at the actor's number of
    expressions, of the natural basis, of the semantic basis on the takes it was made from (in-sample), and of the
    semantic basis each take would have had without it (semantic_held_out_error: what a new take gets). Returns
    (statistics, (expression names, mean fields, semantic shapes), (ks, natural errors, semantic errors, held-out
    semantic errors)), each error array (takes, len(ks))."""
    stats = expression_statistics(coordinates, [take_expression(t) for t in takes])
    order, means, semantic = semantic_modes(displacement, valid, takes, shapes, M)
    ks = np.unique(np.r_[np.linspace(1, len(shapes), min(len(shapes), 25)).astype(int), min(len(order), len(shapes))])
    _, natural = truncation_error(shapes, M, displacement, valid, ks)
    _, coded = truncation_error(semantic, M, displacement, valid, ks)
    held_out = semantic_held_out_error(displacement, valid, takes, shapes, M, ks)
    return stats, (order, means, semantic), (ks, natural, coded, held_out)


def statistics_files(modes_path, displacements_paths, config: dict, statistics, table, semantic,
                     coordinates=None, projected=None):
    """`facemodes statistics` and the workflow's statistics rule: an actor's modes file and its takes'
    displacements files, the takes projected (project_files, with the configuration's coding settings) or read
    from `projected` (a coordinates file of the same takes: the workflow's gathered projections), summarised
    (actor_summary) and written: `statistics` (HDF5) and `table` (CSV), `semantic` (the semantic basis), and with
    `coordinates` the projections too, each with the run's provenance. Returns actor_summary's result."""
    from .. import config as cfg
    from ..io.coordinates import read_coordinates, write_coordinates
    from ..io.provenance import provenance
    from ..io.semantic import write_semantic
    from ..io.statistics import write_statistics

    if projected is None:
        p, d, basis = project_files(modes_path, displacements_paths, **cfg.arguments(config, "project"))
        takes = d.takes
    else:
        basis, d = read_basis_and_takes(modes_path, displacements_paths)
        p, takes = read_coordinates(projected)
        if sorted(takes) != sorted(d.takes):
            raise ValueError(f"{projected} and {', '.join(map(str, displacements_paths))} hold different takes")
    rows = [d.takes.index(t) for t in takes]  # the fields in the coordinates' order of takes
    summary = actor_summary(basis.shapes, basis.mass_translational, p.coordinates, takes, d.displacement[rows],
                            d.valid[rows])
    stats, (order, means, semantic_shapes), _ = summary
    attrs = provenance(config, modes_mesh_sha256=basis.provenance["mesh_sha256"], modes_file=str(modes_path),
                       displacements_file=", ".join(str(x) for x in displacements_paths))
    if coordinates is not None:
        write_coordinates(coordinates, p, takes, basis.frequency_hz, attrs)
    write_statistics(statistics, table, stats, basis.frequency_hz, attrs)
    write_semantic(semantic, order, means, semantic_shapes, attrs)
    return summary


def recognition_file(coordinates_path, table=None):
    """`facemodes recognize` and the workflow's recognition rule: leave-one-take-out recognition of the
    expressions in a coordinates file (leave_one_take_out), and with `table` its confusion matrix as CSV (true
    expression per row, predicted per column). Refused when the takes hold one expression only (there is nothing
    to tell apart) or an expression has one take (it cannot be left out). Returns (accuracy, confusion,
    expression order, take count)."""
    from ..io.coordinates import read_coordinates
    from ..io.csv import write_table

    p, takes = read_coordinates(coordinates_path)
    names = [take_expression(t) for t in takes]
    if len(set(names)) < 2:
        raise ValueError(f"{coordinates_path}: recognition tells expressions apart, and its takes are all of "
                         f"{names[0]!r}")
    # A take left out of an expression that has no other is wrong whatever its coordinates: a score that says
    # nothing of them.
    alone = [n for n in dict.fromkeys(names) if names.count(n) < 2]
    if alone:
        raise ValueError(f"{coordinates_path}: leave-one-take-out recognition needs two takes or more of every "
                         f"expression; one only of {', '.join(alone)}")
    accuracy, confusion, order = leave_one_take_out(p.coordinates, names)
    if table:
        write_table(table, ["true", *order], [[t, *row] for t, row in zip(order, confusion.tolist())],
                    comment=f"leave-one-take-out accuracy {accuracy:.4f}")
    return accuracy, confusion, order, len(takes)


def summary_lines(ks, n_expressions, natural, semantic, held_out) -> list[str]:
    """What `statistics` logs of actor_summary's errors: each basis' median at the actor's number of expressions
    (the semantic basis' means) and at the largest count."""
    counts = sorted({min(n_expressions, int(ks[-1])), int(ks[-1])})
    lines = []
    for label, e in (("natural basis", natural), ("semantic basis, each take held out", held_out),
                     ("semantic basis, in-sample (made from these takes)", semantic)):
        lines.append(f"{label}: median relative error (mass norm) " + ", ".join(
            f"{100 * np.median(e[:, list(ks).index(k)]):.1f} % at k = {k}" for k in counts))
    return lines


def semantic_held_out_error(displacement, valid, takes, shapes, M, ks) -> np.ndarray:
    """Leave one take out: each take coded by the semantic basis made from the actor's other takes (their
    expression means, then the natural modes; semantic_modes), relative error in the mass norm with its first k
    vectors, (takes, len(ks)). The in-sample figure codes a take with a mean it is part of, which flatters it most
    when an expression has few takes; a take whose expression has no other take is coded as a new expression."""
    displacement = np.asarray(displacement, float)
    valid = np.ones(displacement.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    errors = np.zeros((len(displacement), len(ks)))
    for t in range(len(displacement)):
        others = np.arange(len(displacement)) != t
        if not others.any():  # the actor's only take: nothing seen but the natural modes
            basis = semantic_basis(np.zeros((0, *shapes.shape[1:])), shapes, M)
        else:
            _, _, basis = semantic_modes(displacement[others], valid[others],
                                         [name for name, o in zip(takes, others) if o], shapes, M)
        errors[t] = nested_errors(basis, M, displacement[t], valid[t], np.minimum(ks, len(basis)))
    return errors


def nested_errors(shapes, M, field, valid, ks) -> np.ndarray:
    """One field's relative error (mass norm, valid nodes) coded by the first k vectors of `shapes`, for each of
    `ks`: what truncation_error gives (the least squares of project), from one normal matrix. Its Cholesky factor's
    leading k x k block is the first k vectors' factor, so each count's residual is |V|^2 minus a partial sum.
    Falls back to truncation_error when the valid nodes do not see every vector (a singular normal matrix)."""
    ks = np.asarray(ks)
    k = int(ks.max())
    dof = np.repeat(np.asarray(valid, bool), 3)
    Q = _flat(shapes[:k])[dof]
    V = np.asarray(field, float).reshape(-1)[dof]
    d = _diagonal(M)
    mass = sp.diags(d[dof]) if d is not None else sp.csr_matrix(M)[dof][:, dof]  # the valid nodes' mass
    MQ = mass @ Q
    G = Q.T @ MQ
    try:
        L = scipy.linalg.cholesky((G + G.T) / 2, lower=True)
    except np.linalg.LinAlgError:
        L = None
    pivots = np.diag(L) ** 2 if L is not None else None
    if L is None or pivots.min() < 1e-12 * pivots.max():  # project()'s minimum-norm case
        return truncation_error(shapes, M, np.asarray(field)[None], np.asarray(valid)[None], ks)[1][0]
    y = scipy.linalg.solve_triangular(L, MQ.T @ V, lower=True)
    norm2 = V @ (mass @ V)
    if norm2 <= 0:
        return np.zeros(len(ks))
    residual2 = norm2 - np.cumsum(y**2)[ks - 1]
    return np.sqrt(np.clip(residual2 / norm2, 0.0, None))


def project(shapes, M, displacement, valid=None, tikhonov=0.0, method="least-squares",
            prior: CoordinatePrior | None = None, energy: float = 0.0, frequency_hz=None) -> Projection:
    """Coordinates of displacement fields (takes, n, 3) in the basis `shapes` (k, n, 3).

    least-squares (default): minimise |V - Q c|_M over the valid nodes only (the mass matrix restricted to their
    DOFs), plus tikhonov * mean(diag G) * |c|^2 when asked, plus prior.weight * mean(diag G) * (c - mean)^T
    precision (c - mean) with a prior, plus energy * mean(diag G) * sum(f_i^2 c_i^2) / mean(f^2) with the
    modes' frequencies `frequency_hz`: the rebuilt field's strain energy, as a mass-orthonormal basis has
    Q^T K Q = diag((2 pi f)^2), so that the gaps are filled as the shell would bend. For a complete field with none
    of these, c = G^-1 Q^T M V, which is the paper's l_i = V^T M Q_i when the translational parts are orthonormal
    (G = I). The residual is the data term's.
    inner: the paper's l_i = V^T M Q_i as it stands, with masked nodes counted as zero displacement.
    """
    displacement = np.asarray(displacement, float)
    if displacement.ndim == 2:
        displacement = displacement[None]
    takes, n, _ = displacement.shape
    if shapes.shape[1] != n:
        raise ValueError(f"the fields have {n} vertices, the basis {shapes.shape[1]}")
    valid = np.ones((takes, n), bool) if valid is None else np.broadcast_to(np.asarray(valid, bool), (takes, n))
    Q = _flat(shapes)
    k = Q.shape[1]
    if prior is not None and (method != "least-squares" or len(prior.mean) != k):
        raise ValueError(f"a prior of {len(prior.mean)} coordinates serves a least-squares projection on as many "
                         f"modes, not {method} on {k}")
    stiffness = np.zeros(k)
    if energy:
        f2 = np.square(np.asarray(frequency_hz, float)[:k]) if frequency_hz is not None else None
        if f2 is None or len(f2) != k or method != "least-squares":
            raise ValueError(f"the strain-energy term needs the frequencies of the {k} modes and least squares")
        stiffness = energy * f2 / max(f2.mean(), 1e-300)
    coords = np.zeros((takes, k))
    condition = np.ones(takes)
    if valid.all():
        # Complete fields (the usual case): no masked copy of the fields.
        dof_valid = np.ones((1, 3 * n), bool)
        dof_valid = np.broadcast_to(dof_valid, (takes, 3 * n))
        V = displacement.reshape(takes, -1)
    else:
        dof_valid = np.repeat(valid, 3, axis=1)  # (takes, 3n)
        V = np.where(dof_valid, displacement.reshape(takes, -1), 0.0)  # (takes, 3n)
    norm2_V = _mass_norm2(M, V)  # masked DOFs are zero in V, so this is the valid part
    norm2_R = np.zeros(takes)
    if method == "inner":
        coords = (M @ V.T).T @ Q
        R = V - np.where(dof_valid, coords @ Q.T, 0.0)
        norm2_R = _mass_norm2(M, R)
    elif method == "least-squares":
        # Takes that share a mask share the normal matrix: factor it once per mask.
        groups: dict[bytes, list[int]] = {}
        if valid.all():
            groups[b""] = list(range(takes))
        else:
            for t, key in enumerate(np.packbits(valid, axis=1)):
                groups.setdefault(key.tobytes(), []).append(t)
        for members in groups.values():
            dof = dof_valid[members[0]]
            complete = dof.all()
            Qv = Q if complete else Q[dof]
            d = _diagonal(M)
            if d is not None:  # a lumped mass: a row scaling, not a sparse product
                MQ = Qv * (d if complete else d[dof])[:, None]
            else:
                MQ = (M if complete else M[dof][:, dof]) @ Qv
            G = Qv.T @ MQ
            G = (G + G.T) / 2
            w = scipy.linalg.eigvalsh(G)
            condition[members] = w[-1] / w[0] if w[0] > 1e-300 else np.inf
            normal = G + tikhonov * np.mean(np.diag(G)) * np.eye(k) if tikhonov else G
            rows = V if len(members) == takes else V[members]
            rhs = (rows if complete else rows[:, dof]) @ MQ  # (takes in group, k)
            pulled = rhs
            if energy:
                normal = normal + np.mean(np.diag(G)) * np.diag(stiffness)
            if prior is not None:
                scale = prior.weight * np.mean(np.diag(G))
                normal = normal + scale * prior.precision
                pulled = rhs + scale * (prior.precision @ prior.mean)
            if tikhonov or energy or prior is not None or condition[members[0]] < 1e12:
                c = scipy.linalg.solve(normal, pulled.T, assume_a="pos").T
            else:
                # Modes the valid nodes do not see at all: the minimum-norm fit, and the condition says so.
                c = scipy.linalg.lstsq(normal, rhs.T)[0].T
            coords[members] = c
            # |V - Q c|^2 on the valid nodes, without forming the residual field: V'MV - 2 c'Q'MV + c'Gc.
            norm2_R[members] = norm2_V[members] - 2 * np.einsum("ij,ij->i", c, rhs) + np.einsum("ij,jk,ik->i", c, G, c)
    else:
        raise ValueError(f"method must be 'least-squares' or 'inner', not {method!r}")
    ratio = np.maximum(norm2_R, 0.0) / np.where(norm2_V > 0, norm2_V, 1.0)
    # The expanded form cancels to round-off for fields (nearly) in the span: form those residuals explicitly.
    close = np.flatnonzero(ratio < 1e-8)
    if len(close):
        R = V[close] - np.where(dof_valid[close], coords[close] @ Q.T, 0.0)
        ratio[close] = np.einsum("ij,ij->i", R, (M @ R.T).T) / np.where(norm2_V[close] > 0, norm2_V[close], 1.0)
    residual = np.sqrt(np.maximum(ratio, 0.0))
    return Projection(coords, residual, valid.mean(axis=1), condition, method)


def synthesize(shapes, coordinates) -> np.ndarray:
    """Displacement (..., n, 3) from coordinates (..., k): the basis' reverse."""
    return np.tensordot(np.asarray(coordinates, float), shapes[: np.shape(coordinates)[-1]], axes=(-1, 0))


# ---------------------------------------------------------------- per-actor statistics


def expression_statistics(coordinates: np.ndarray, expressions: list[str]) -> ExpressionStatistics:
    names = sorted(set(expressions), key=expressions.index)
    labels = np.array(expressions)
    mean, std, count = [], [], []
    for name in names:
        c = coordinates[labels == name]
        mean.append(c.mean(axis=0))
        std.append(c.std(axis=0, ddof=1) if len(c) > 1 else np.zeros(c.shape[1]))
        count.append(len(c))
    mean, std = np.array(mean), np.array(std)
    reliability = np.linalg.norm(std, axis=1) / np.maximum(np.linalg.norm(mean, axis=1), np.finfo(float).tiny)
    return ExpressionStatistics(names, np.array(count), mean, std, reliability)


# ---------------------------------------------------------------- semantic modes


def expression_means(displacement, valid, expressions: list[str], shapes, M, tikhonov: float = 1e-6):
    """Each expression's mean displacement field (E, n, 3) over its takes, node by node over the takes that
    measured the node; a node that no take measured gets the natural basis' fit of that mean (least squares on the
    measured nodes), so the mean is hole-free. Returns (names in first-seen order, means)."""
    displacement = np.asarray(displacement, float)
    valid = np.ones(displacement.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    labels = np.array(expressions)
    names = sorted(set(expressions), key=expressions.index)
    means = []
    for name in names:
        sel = labels == name
        count = valid[sel].sum(axis=0)
        mean = (displacement[sel] * valid[sel][..., None]).sum(axis=0) / np.maximum(count, 1)[:, None]
        holes = count == 0
        if holes.any():
            fit = project(shapes, M, mean, ~holes, tikhonov=tikhonov)
            mean[holes] = synthesize(shapes, fit.coordinates[0])[holes]
        means.append(mean)
    return names, np.array(means)


def semantic_basis(principal: np.ndarray, shapes: np.ndarray, M: sp.spmatrix, tol: float = 1e-8) -> np.ndarray:
    """The semantic basis (k', n, 3): the principal expressions (fields (E, n, 3), e.g. the actor's mean
    expressions) first, then the natural modes in order, Gram-Schmidt in the translational mass product (twice, for
    round-off), dropping vectors that became dependent. S^T M S = I; the span is the natural basis' and the
    principal fields' (they are used whole: their natural projections leave out most of a face's motion, which is
    largely along the skin, where the shell's low modes hardly move)."""
    candidates = np.concatenate([np.asarray(principal, float).reshape(len(principal), np.asarray(shapes)[0].size),
                                 np.asarray(shapes, float).reshape(len(shapes), -1)])
    basis = np.zeros_like(candidates)
    count = 0
    for a in candidates:
        size = np.sqrt(a @ (M @ a))
        B = basis[:count]
        for _ in range(2):
            a = a - B.T @ (B @ (M @ a))
        norm = np.sqrt(max(a @ (M @ a), 0.0))
        if norm > tol * size:
            basis[count] = a / norm
            count += 1
    return basis[:count].reshape(count, -1, 3)


def semantic_modes(displacement: np.ndarray, valid: np.ndarray, takes, shapes: np.ndarray, M: sp.spmatrix):
    """The actor's semantic basis from its takes ("EXPRESSION/TAKE" names): the mean expression fields first, the
    natural modes made mass-orthogonal to them. Returns (expression names, means (E, n, 3), shapes (k', n, 3))."""
    order, means = expression_means(displacement, valid, [take_expression(t) for t in takes], shapes, M)
    return order, means, semantic_basis(means, shapes, M)


def variation_modes(displacement, valid, expressions: list[str], means, M, n_modes: int) -> np.ndarray:
    """Within-expression variation modes (n_modes, n, 3): the principal components, in the mass product, of every
    take's deviation from its expression's mean (`means`, in the first-seen order of `expressions`), over the
    nodes the take measured. Sorted by the variance they explain; fewer when the takes span fewer."""
    displacement = np.asarray(displacement, float)
    valid = np.ones(displacement.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    names = sorted(set(expressions), key=expressions.index)
    index = np.array([names.index(e) for e in expressions])
    D = np.where(valid[..., None], displacement - np.asarray(means)[index], 0.0).reshape(len(displacement), -1)
    C = D @ (M @ D.T)  # takes x takes: the deviations' mass-product Gram matrix
    w, U = np.linalg.eigh((C + C.T) / 2)
    order = np.argsort(w)[::-1]
    keep = [i for i in order[:n_modes] if w[i] > 1e-12 * max(w[order[0]], np.finfo(float).tiny)]
    modes = (U[:, keep].T @ D) / np.sqrt(w[keep])[:, None]
    return modes.reshape(len(keep), -1, 3)


# ---------------------------------------------------------------- compression


def truncation_error(shapes, M, displacement, valid=None, ks=None, order="mode") -> tuple[np.ndarray, np.ndarray]:
    """Relative reconstruction error in the mass norm against the number of kept basis vectors.

    order "mode": the first k vectors; "energy": per take, the k vectors with the largest coordinates (the
    basis' M-weighted energy) of the full fit, refitted on those. Returns (ks, errors (takes, len(ks))).
    """
    k_all = len(shapes)
    ks = np.arange(1, k_all + 1) if ks is None else np.asarray(ks)
    displacement = np.asarray(displacement, float).reshape(-1, shapes.shape[1], 3)
    errors = np.zeros((len(displacement), len(ks)))
    if order == "mode":
        for j, k in enumerate(ks):
            errors[:, j] = project(shapes[:k], M, displacement, valid).residual
    elif order == "energy":
        full = project(shapes, M, displacement, valid).coordinates
        for t in range(len(displacement)):
            ranking = np.argsort(-np.abs(full[t]), kind="stable")
            v = None if valid is None else np.asarray(valid)[t]
            for j, k in enumerate(ks):
                errors[t, j] = project(shapes[np.sort(ranking[:k])], M, displacement[t], v).residual[0]
    else:
        raise ValueError(f"order must be 'mode' or 'energy', not {order!r}")
    return ks, errors


# ---------------------------------------------------------------- recognition


def classify(coordinates: np.ndarray, stats: ExpressionStatistics, shrinkage: float = 0.1) -> np.ndarray:
    """The expression of each take (rows of `coordinates`) by the smallest Mahalanobis distance to the actor's
    expression means, with a pooled diagonal covariance shrunk toward its average (few takes per expression)."""
    var = np.average(stats.std**2, axis=0, weights=np.maximum(stats.n_takes - 1, 0) + 1e-12)
    var = (1 - shrinkage) * var + shrinkage * var.mean() + np.finfo(float).tiny
    d2 = (((coordinates[:, None, :] - stats.mean[None]) ** 2) / var).sum(axis=2)
    return np.array(stats.expressions)[np.argmin(d2, axis=1)]


NEUTRAL = "neutral"  # the face at rest: coordinates 0, a class of its own when frames of a sequence are read


def recognize_frames(coordinates: np.ndarray, stats: ExpressionStatistics, shrinkage: float = 0.1):
    """Each frame of a sequence (rows of `coordinates`) recognised among the actor's expressions and the neutral
    (coordinates 0), as classify does (the pooled diagonal covariance, shrunk), on the coordinates both have.
    Returns (labels (frames,), confidence (frames,): the winning class's posterior under equal priors, 0 to 1)."""
    k = min(coordinates.shape[1], stats.mean.shape[1])
    var = np.average(stats.std[:, :k] ** 2, axis=0, weights=np.maximum(stats.n_takes - 1, 0) + 1e-12)
    var = (1 - shrinkage) * var + shrinkage * var.mean() + np.finfo(float).tiny
    means = np.vstack([stats.mean[:, :k], np.zeros(k)])
    d2 = (((coordinates[:, None, :k] - means[None]) ** 2) / var).sum(axis=2)
    log_p = -0.5 * (d2 - d2.min(axis=1, keepdims=True))
    posterior = np.exp(log_p) / np.exp(log_p).sum(axis=1, keepdims=True)
    return np.array([*stats.expressions, NEUTRAL])[np.argmax(posterior, axis=1)], posterior.max(axis=1)


def leave_one_take_out(coordinates: np.ndarray, expressions: list[str]) -> tuple[float, np.ndarray, list[str]]:
    """Leave-one-take-out accuracy, the confusion matrix (true x predicted) and the expression order."""
    labels = np.array(expressions)
    names = sorted(set(expressions), key=expressions.index)
    confusion = np.zeros((len(names), len(names)), int)
    for t in range(len(labels)):
        keep = np.arange(len(labels)) != t
        stats = expression_statistics(coordinates[keep], list(labels[keep]))
        predicted = classify(coordinates[t : t + 1], stats)[0]
        confusion[names.index(labels[t]), names.index(predicted)] += 1
    return float(np.trace(confusion) / confusion.sum()), confusion, names


