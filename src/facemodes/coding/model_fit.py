"""Fitting the shell model to an actor's measured takes, and the model-independent measure of coding error.

The natural modes code an expression well only when the model behaves like the face: membrane and bending
together (a thick shell), a border that moves where the measured border moves, soft where the face moves most.
This module measures how well a basis codes measured fields in one norm that does not depend on the model (vertex
areas: a model's mass matrix depends on its thickness, and a fit measured in its own mass norm could win by making
the regions it codes badly light), while the projection itself keeps the model's mass (l = V^T M Q, least squares
on the valid nodes), and it chooses the model's parameters by a small derivative-free search.

Units: mm; errors are relative (0..1) or per-vertex RMS in mm.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import projection as coding
from ..config import default as config_default, validate as validate_config
from ..fem import laplace_beltrami, modal_basis as fem, symmetry
from ..fem import shell_model
from ..fem.laplace_beltrami import vertex_areas  # the error's norm
from ..io import fragment as fragment_file
from ..io.mesh import vertex_normals


# ---------------------------------------------------------------- the model-independent error


def area_errors(fields, coded, valid, areas):
    """Per take: the relative error |V - V'| / |V| in the area norm over the valid nodes, and the per-vertex RMS
    error (area-weighted, mm)."""
    fields, coded = np.asarray(fields, float), np.asarray(coded, float)
    w = np.asarray(valid, float) * areas[None]
    r2 = np.einsum("tn,tnc->t", w, (fields - coded) ** 2)
    v2 = np.einsum("tn,tnc->t", w, fields**2)
    return np.sqrt(r2 / np.where(v2 > 0, v2, 1.0)), np.sqrt(r2 / w.sum(axis=1))


def coded_fields(shapes, M, fields, valid):
    """The fields rebuilt from their coordinates in `shapes` (least squares in the basis' mass M on the valid
    nodes)."""
    p = coding.project(shapes, M, fields, valid)
    return coding.synthesize(shapes, p.coordinates), p.coordinates


def errors_by_order(shapes, M, fields, valid, areas, ks):
    """Relative area-norm error (takes, len(ks)) and RMS mm of the first k basis vectors."""
    rel = np.zeros((len(fields), len(ks)))
    rms = np.zeros_like(rel)
    for j, k in enumerate(ks):
        coded, _ = coded_fields(shapes[:k], M, fields, valid)
        rel[:, j], rms[:, j] = area_errors(fields, coded, valid, areas)
    return rel, rms


def _subset_errors(shapes, M, field, valid, areas, subsets):
    """Relative area-norm error of one take coded with each subset (index arrays) of the basis: least squares in
    the basis' mass on the take's valid nodes, the masked normal matrix formed once for all subsets."""
    dof = np.repeat(np.asarray(valid, bool), 3)
    Q = shapes.reshape(len(shapes), -1)[:, dof]  # (k, valid DOFs)
    MQ = (M[dof][:, dof] @ Q.T).T
    G = Q @ MQ.T
    rhs = MQ @ field.reshape(-1)[dof]
    out = []
    for keep in subsets:
        c = np.linalg.solve(G[np.ix_(keep, keep)], rhs[keep])
        coded = np.tensordot(c, shapes[keep], axes=1)
        out.append(area_errors(field[None], coded[None], np.asarray(valid)[None], areas)[0][0])
    return np.array(out)


def errors_by_largest(shapes, M, fields, valid, areas, ks):
    """Per take, the k / 2 vectors with the largest coordinates of the full fit, refitted on those: k numbers per
    take, as the k / 2 coordinates need their k / 2 indices. Relative area-norm error (takes, len(ks))."""
    _, full = coded_fields(shapes, M, fields, valid)
    rel = np.zeros((len(fields), len(ks)))
    for t in range(len(fields)):
        ranking = np.argsort(-np.abs(full[t]), kind="stable")
        subsets = [np.sort(ranking[: max(1, k // 2)]) for k in ks]
        rel[t] = _subset_errors(shapes, M, fields[t], valid[t], areas, subsets)
    return rel


def errors_by_actor_set(shapes, M, fields, valid, areas, ks, expressions):
    """Indices fixed per actor: the k vectors with the largest mean squared coordinates over the actor's takes of
    the other expressions (leave one expression out), then k numbers per take. Relative error (takes, len(ks))."""
    _, full = coded_fields(shapes, M, fields, valid)
    labels = np.array(expressions)
    rel = np.zeros((len(fields), len(ks)))
    for e in sorted(set(expressions)):
        held = labels == e
        energy = (full[~held] ** 2).mean(axis=0)
        ranking = np.argsort(-energy, kind="stable")
        subsets = [np.sort(ranking[:k]) for k in ks]
        for t in np.flatnonzero(held):
            rel[t] = _subset_errors(shapes, M, fields[t], valid[t], areas, subsets)
    return rel


def semantic_held_out(shapes, M, fields, valid, areas, expressions, ks, n_variation=2):
    """The semantic route, leave one take out: each take coded with a basis made from the actor's other takes
    only: their expression means, then `n_variation` within-expression variation modes, then the natural modes
    (mass Gram-Schmidt, coding.semantic_basis). Relative area-norm error (takes, len(ks)) with the first k."""
    rel = np.zeros((len(fields), len(ks)))
    for t in range(len(fields)):
        others = np.arange(len(fields)) != t
        names = [e for e, o in zip(expressions, others) if o]
        _, means = coding.expression_means(fields[others], valid[others], names, shapes, M)
        variation = coding.variation_modes(fields[others], valid[others], names, means, M, n_variation)
        basis = coding.semantic_basis(np.concatenate([means, variation]), shapes, M)
        for j, k in enumerate(ks):
            coded, _ = coded_fields(basis[:k], M, fields[t : t + 1], valid[t : t + 1])
            rel[t, j] = area_errors(fields[t : t + 1], coded, valid[t : t + 1], areas)[0][0]
    return rel


def normal_share(vertices, faces, fields, valid, areas):
    """Per take, the share of the field's squared area norm that is normal to the skin."""
    n = vertex_normals(np.asarray(vertices, float), faces)
    w = np.asarray(valid, float) * areas[None]
    normal2 = np.einsum("tn,tn->t", w, np.einsum("tnc,nc->tn", fields, n) ** 2)
    return normal2 / np.einsum("tn,tnc->t", w, fields**2)


def laplace_beltrami_basis(vertices, faces, n_vectors, border="dirichlet"):
    """The reference smooth basis (facemodes.fem.laplace_beltrami): `n_vectors` shapes (k, n, 3),
    area-orthonormal, and their mass (diag of the areas)."""
    shapes, _, M = laplace_beltrami.eigenfunctions(vertices, faces, n_vectors, border)
    return shapes, M


def learned_reference(reference, areas, fields, valid, n_components: int, k: int):
    """What a basis learned from an actor's fields reaches beside a smooth one, with no shell involved: the fields'
    first `n_components` principal components in the area norm (fewer if the fields have fewer), then the
    area-orthonormal `reference` (k', n, 3; laplace_beltrami_basis) with those taken out, in its order: k shapes
    (k, n, 3), area-orthonormal; the first j of them are what k = j gives. Invalid nodes count as still, as in
    fem.soften."""
    M = sp.diags(np.repeat(np.asarray(areas, float), 3), format="csr")
    still = np.where(np.asarray(valid, bool)[..., None], fields, 0.0)
    learned = laplace_beltrami.principal_directions(still, M, min(n_components, k))
    return laplace_beltrami.learned_then_generic(np.asarray(reference)[:k], M, learned)


def learned_reference_held_out(reference, areas, fields, valid, expressions, training, components, ks):
    """Relative area-norm error {n_components: (takes, len(ks))} of each take coded by learned_reference made
    from the fields that `training(expression)` (a mask over the takes) allows, every expression in turn."""
    fields, valid = np.asarray(fields, float), np.asarray(valid, bool)
    names = np.array(expressions)
    M = sp.diags(np.repeat(np.asarray(areas, float), 3), format="csr")
    held = {p: np.zeros((len(fields), len(ks))) for p in components}
    for e in sorted(set(expressions)):
        train, test = np.asarray(training(e), bool) & (names != e), names == e
        for p in components:
            shapes = learned_reference(reference, areas, fields[train], valid[train], p, max(ks))
            held[p][test] = errors_by_order(shapes, M, fields[test], valid[test], areas, ks)[0]
    return held


# ---------------------------------------------------------------- a stiffness map from the actor's fields


def surface_gradient_energy(vertices, faces, fields, valid, areas):
    """Per triangle: the mean over the fields (each scaled to unit area norm) of |grad V|^2 on the surface, the
    triangle's share of the fields' deformation (zero where a corner is invalid)."""
    p = np.asarray(vertices, float)[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    twice_area = np.linalg.norm(n, axis=1)
    unit = n / twice_area[:, None]
    hats = np.stack([np.cross(unit, p[:, (i + 2) % 3] - p[:, (i + 1) % 3]) / twice_area[:, None] for i in range(3)],
                    axis=1)  # (m, 3 corners, 3): the gradients of the linear hat functions
    total = np.zeros(len(faces))
    for field, ok in zip(fields, valid):
        u = np.where(ok[:, None], field, 0.0)
        norm = np.sqrt(np.einsum("n,nc->", areas * ok, u**2))
        if norm == 0:
            continue
        grad = np.einsum("mic,mij->mcj", hats, u[faces] / norm)  # (m, 3 space, 3 components)
        total += np.where(ok[faces].all(axis=1), np.einsum("mcj->m", grad**2), 0.0)
    return total / max(len(fields), 1)


def smoothed_over_neighbours(faces, values, rounds: int = 2):
    """Per-face values averaged through the vertices they share, `rounds` times."""
    m, n = len(faces), int(faces.max()) + 1
    incidence = sp.csr_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), faces.ravel())), shape=(m, n))
    count = np.asarray(incidence.sum(axis=0)).ravel()
    for _ in range(rounds):
        values = incidence @ ((incidence.T @ values) / np.maximum(count, 1)) / 3
    return values


def stiffness_map(vertices, faces, basis, fields, valid, k: int = 50, exponent: float = 0.4):
    """A factor on E per face from an actor's fields: softer where the fields' residual on the first k modes of
    `basis` deforms the surface most, (residual energy / its median)^-exponent, smoothed over neighbouring faces,
    within 1e-3..1e3 and with geometric mean 1 (the mass stays). The modes of the model with this factor follow
    the fields where the basis coded them worst."""
    areas = vertex_areas(vertices, faces)
    coded, _ = coded_fields(basis.shapes[:k], basis.mass_translational, fields, valid)
    residual = np.where(np.asarray(valid)[..., None], np.asarray(fields) - coded, 0.0)
    energy = surface_gradient_energy(vertices, faces, residual, valid, areas)
    median = np.median(energy[energy > 0]) if np.any(energy > 0) else 1.0
    log_factor = -exponent * np.log(np.maximum(energy, 1e-2 * median) / median)
    log_factor = np.clip(smoothed_over_neighbours(faces, log_factor), np.log(1e-3), np.log(1e3))
    return np.exp(log_factor - log_factor.mean())


def stiffness_map_held_out(vertices, faces, fields, valid, groups, config, basis, ks, n_modes, k, exponent):
    """Relative area-norm error (takes, len(ks)) by mode order of each take coded by the model `config` with the
    stiffness map the takes of the other groups made (`groups`: a group label per take; the map from their residual
    on the first k modes of `basis`, config's own)."""
    areas = vertex_areas(vertices, faces)
    held = np.zeros((len(fields), len(ks)))
    for g in np.unique(groups):
        train, test = groups != g, groups == g
        factor = stiffness_map(vertices, faces, basis, fields[train], valid[train], k, exponent)
        mapped = basis_for(vertices, faces, with_stiffness_map(config, vertices, faces, factor), n_modes)
        held[test] = errors_by_order(mapped.shapes, mapped.mass_translational, fields[test], valid[test], areas,
                                     ks)[0]
    return held


def softened_held_out(natural, K, M, fields, valid, expressions, training, softenings, ks, only=None, held=None,
                      weighting: str = "normalized", mirror=None):
    """Relative area-norm error {softening: (takes, len(ks))} by mode order of each take coded by the shell softened
    along the actor's fields that `training(expression)` (a mask over the takes) allows, for every expression in
    turn, or those in `only` (the other rows stay 0); fem.soften on the natural basis `natural` of the model with
    stiffness K and mass M, its border holding the DOFs `held`, the softening shared by `weighting`; along the
    fields' mirror images through `mirror` too (a symmetry.MirrorPlane), when given."""
    areas = vertex_areas(natural.vertices, natural.faces)
    fields, valid = np.asarray(fields, float), np.asarray(valid, bool)
    names = np.array(expressions)
    still = np.where(valid[..., None], fields, 0.0)  # invalid nodes count as still
    images = None if mirror is None else symmetry.mirrored(natural.vertices, natural.faces, still, mirror)[0]
    # (`held` is the border's DOFs: the errors go to their own name, so that soften gets the DOFs.)
    errors = {s: np.zeros((len(fields), len(ks))) for s in softenings}
    for e in sorted(set(expressions) if only is None else set(only)):
        train, test = np.asarray(training(e), bool) & (names != e), names == e
        learned = still[train] if images is None else np.concatenate([still[train], images[train]])
        if not np.abs(learned).any():  # nothing it may learn from: the natural modes
            for s in softenings:
                errors[s][test] = errors_by_order(natural.shapes[:max(ks)], natural.mass_translational,
                                                  fields[test], valid[test], areas, ks)[0]
            continue
        for s, basis in zip(softenings, fem.soften(natural, K, M, learned, softenings, max(ks), held, weighting)):
            errors[s][test] = errors_by_order(basis.shapes, basis.mass_translational, fields[test], valid[test],
                                              areas, ks)[0]
    return errors


def with_stiffness_map(config: dict, vertices, faces, factor, exponent: float | None = None) -> dict:
    """The configuration with `factor` as its material.stiffness_map (the regions stay)."""
    cfg = copy.deepcopy(config)
    cfg["material"]["stiffness_map"] = shell_model.encode_stiffness_map(factor, vertices, faces, exponent)
    return cfg


# ---------------------------------------------------------------- the model's parameters


# Package 0.2's default model, which the fit's figures show beside the fitted and the configured one.
PACKAGE_0_2_MODEL = {"thickness": {"default_mm": 1.0, "upper_mm": 3.0, "regions": []}, "material": {"regions": []},
                     "modes": {"boundary": "clamped", "softening": 0.0}}

# The fitted parameters: names, bounds and how each enters the configuration.
PARAMETERS = {
    "thickness_mm": (1.0, 200.0),  # the shell's thickness away from the soft region
    "soft_ratio": (0.05, 1.0),  # the soft region's thickness over it (mouth and cheeks)
    "soft_stiffness": (0.02, 1.0),  # the factor on E in the same region (a softer material, the same mass)
}


def model_config(base: dict, thickness_mm: float, soft_ratio: float = 1.0, boundary: str = "clamped",
                 soft_stiffness: float = 1.0, soft_radius_mm: float = 45.0, soft_below_nose_tip_mm: float = 30.0,
                 soft_transition_mm: float = 30.0) -> dict:
    """A configuration with the given model: uniform `thickness_mm`, and within a sphere about the mouth (centre
    `soft_below_nose_tip_mm` below the nose tip), blended over `soft_transition_mm`, `soft_ratio` times that
    thickness and `soft_stiffness` times Young's modulus."""
    cfg = copy.deepcopy(base)
    t = cfg["thickness"]
    t.update(default_mm=float(thickness_mm), upper_mm=None, transition_mm=0.0, regions=[])
    sphere = {"radius_mm": float(soft_radius_mm), "below_nose_tip_mm": float(soft_below_nose_tip_mm),
              "behind_nose_tip_mm": 0.0, "transition_mm": float(soft_transition_mm)}
    if soft_ratio != 1.0:
        t["regions"] = [{"thickness_mm": float(thickness_mm * soft_ratio), **sphere}]
    cfg["material"]["regions"] = [{"stiffness_factor": float(soft_stiffness), **sphere}] if soft_stiffness != 1.0 \
        else []
    cfg["material"]["stiffness_map"] = None  # a map belongs to a fit (fit_model), not to these parameters
    cfg["modes"]["softening"] = 0.0  # nor a softening: softened along its takes, a model would code them in-sample
    cfg["modes"]["boundary"] = boundary
    return cfg


@dataclass
class Evaluation:
    params: dict
    errors: np.ndarray  # (takes, len(ks)) relative area-norm error by mode order
    objective: float


@dataclass
class Fit:
    config: dict  # the fitted configuration (whole)
    fragment: dict  # the keys the fit chose, as a config fragment
    params: dict
    ks: list
    evaluations: list = field(default_factory=list)
    cross_validated: dict = field(default_factory=dict)  # {k: median held-out-expression error}
    # The stiffness map's trial: {"exponent": chosen or None, "without": {k: median error of the searched model},
    # "held_out": {k: median error, every field coded by a map its expression had no part in}}
    stiffness_map: dict = field(default_factory=dict)
    # The softening's trial: {"softening": chosen or None, "without": {k: median error}, "held_out": {k: median
    # error, every expression coded by the model softened along the other expressions' takes}}
    softening: dict = field(default_factory=dict)


def basis_for(vertices, faces, config, n_modes, deformations=None):
    """The configuration's basis (softened along `deformations` when its modes.softening is above 0)."""
    if config["modes"]["softening"] == 0:
        deformations = None
    return fem.build_modal_basis(vertices, faces, config, n_modes=n_modes, solver="scipy",
                                 deformations=deformations)


def evaluate(vertices, faces, fields, valid, areas, config, ks, n_modes, with_basis: bool = False):
    """The fields' relative area-norm errors (takes, len(ks)) by mode order in the configuration's basis (and the
    basis, with_basis)."""
    basis = basis_for(vertices, faces, config, n_modes, np.where(np.asarray(valid)[..., None], fields, 0.0))
    rel, _ = errors_by_order(basis.shapes, basis.mass_translational, fields, valid, areas, ks)
    return (rel, basis) if with_basis else rel


def _per_expression(errors, expressions):
    labels = np.array(expressions)
    names = sorted(set(expressions), key=list(expressions).index)
    return names, np.array([errors[labels == e].mean(axis=0) for e in names])  # (E, len(ks))


# The fewest expressions whose held-out trial may choose a basis made from the takes: with two, each fold learns
# from one expression and is judged on one (the learning curve, bench/few_expressions.py, lost there).
MIN_EXPRESSIONS = 3
# The basis trial's sign test: a candidate must beat the generic basis on so many held-out expressions that a basis
# no better than it would do so by chance at most this often (a coin per expression).
CHANCE = 0.25
LEARNED = (2, 5, 10, 20, 40)  # the basis trial's learned directions before the generic basis (at most the takes' rank)
SOFTENINGS = tuple(config_default("fit.softenings"))  # the basis trial's: 1/10 to 1/1000 of the energy left


def fit_model(vertices, faces, fields, valid, expressions, base_config, ks=(20, 50, 100, 200), n_modes=None,
              boundaries=("clamped", "mixed", "free"), max_evaluations=24, map_exponents=(0.3, 0.5),
              map_groups: int = 5, map_k: int | None = None, softenings=None, log=None, generic: bool = True,
              learned=LEARNED) -> Fit:
    """The model for an actor, from its takes (fields (takes, n, 3) mm on the FE nodes, valid (takes, n)).

    For each border condition in `boundaries`, a Nelder-Mead search (in log parameters, within PARAMETERS'
    bounds, `max_evaluations` solves) over the thickness, the soft region's thickness ratio and its factor on
    Young's modulus minimises the mean over `ks`
    of the mean over expressions of the relative area-norm error by mode order. Cross-validation, leave one
    expression out: for each expression, the evaluated model best on the others codes it; the median of those
    held-out errors is reported per k (what to expect of an expression the fit did not see). Then, on the model
    found, a stiffness map (`map_exponents`) is tried with expressions held out, and kept when held-out
    expressions are coded better; then the basis trial (fit_softening: softenings along the takes, `softenings`,
    and with `generic` the generic basis, alone and after `learned` directions) chooses the basis."""
    from scipy.optimize import minimize

    say = log or (lambda message: None)
    ks = sorted(int(k) for k in ks)
    n_modes = n_modes or max(ks)
    areas = vertex_areas(vertices, faces)
    evaluations: list[Evaluation] = []
    best_basis = {}  # the best model's basis so far, for the stiffness map (one basis kept, not solved again)
    lo = np.log([b[0] for b in PARAMETERS.values()])
    hi = np.log([b[1] for b in PARAMETERS.values()])

    def run(x, boundary):
        x = np.clip(x, lo, hi)
        params = dict(zip(PARAMETERS, np.exp(x).round(4).tolist()), boundary=boundary)
        for e in evaluations:
            if e.params == params:
                return e.objective
        cfg = model_config(base_config, **params)
        rel, basis = evaluate(vertices, faces, fields, valid, areas, cfg, ks, n_modes, with_basis=True)
        _, per_e = _per_expression(rel, expressions)
        objective = float(per_e.mean())
        if all(objective < e.objective for e in evaluations):  # the first of equals, as min() below picks
            best_basis["basis"] = basis
        evaluations.append(Evaluation(params, rel, objective))
        say(f"  {boundary}: thickness {params['thickness_mm']:.3g} mm, soft ratio {params['soft_ratio']:.3g}, "
            f"soft stiffness {params['soft_stiffness']:.3g}: mean error " + ", ".join(f"k={k} {100 * m:.1f} %" for k, m in zip(ks, per_e.mean(axis=0))))
        return objective

    start = np.log([50.0, 0.5, 0.3])
    steps = np.diag(np.log([3.0, 0.3, 0.3]))
    for boundary in boundaries:
        minimize(run, start, args=(boundary,), method="Nelder-Mead",
                 options=dict(maxfev=max_evaluations, xatol=0.05, fatol=1e-4,
                              initial_simplex=[start, *(start + steps)]))
    best = min(evaluations, key=lambda e: e.objective)
    cfg = model_config(base_config, **best.params)
    cfg, map_trial = _fit_stiffness_map(vertices, faces, fields, valid, expressions, cfg, best_basis["basis"], ks,
                                        n_modes, areas, map_exponents, map_groups, map_k, say)
    cfg, softening_trial = fit_softening(vertices, faces, fields, valid, expressions, cfg, ks, n_modes,
                                         SOFTENINGS if softenings is None else softenings, log=say,
                                         learned=learned, generic=generic)
    fragment = {"thickness": {k: cfg["thickness"][k] for k in ("default_mm", "upper_mm", "transition_mm",
                                                                  "regions")},
                "material": {"regions": cfg["material"]["regions"],
                             "stiffness_map": cfg["material"]["stiffness_map"]},
                "modes": {"boundary": cfg["modes"]["boundary"], "basis": cfg["modes"]["basis"],
                          "learned_directions": cfg["modes"]["learned_directions"],
                          "softening": cfg["modes"]["softening"],
                          "softening_weighting": cfg["modes"]["softening_weighting"],
                          "softening_mirrored": cfg["modes"]["softening_mirrored"]}}
    if cfg["modes"]["boundary"] == "mixed":
        fragment["modes"]["mixed"] = cfg["modes"].get("mixed", {})
    # Leave one expression out over the evaluated models.
    names, _ = _per_expression(evaluations[0].errors, expressions)
    per_model = np.array([_per_expression(e.errors, expressions)[1] for e in evaluations])  # (models, E, ks)
    held = []
    for i in range(len(names)):
        others = np.delete(per_model, i, axis=1).mean(axis=(1, 2))
        held.append(per_model[int(np.argmin(others)), i])
    held = np.array(held)
    cross = {k: float(np.median(held[:, j])) for j, k in enumerate(ks)}
    return Fit(cfg, fragment, best.params, ks, evaluations, cross, map_trial, softening_trial)


def wins_needed(n_expressions: int, chance: float = CHANCE) -> int:
    """The fewest of `n_expressions` held-out expressions a candidate must code at or below the generic basis: the
    least m with P(at least m of n) <= chance for a fair coin per expression (n + 1 if none is)."""
    from scipy.stats import binom

    return next((m for m in range(n_expressions + 1) if binom.sf(m - 1, n_expressions, 0.5) <= chance),
                n_expressions + 1)


def fit_softening(vertices, faces, fields, valid, expressions, cfg, ks, n_modes, softenings=SOFTENINGS,
                  unseen=None, log=None, learned=LEARNED, generic=True, shell=True):
    """fit_model's basis trial on the model found (cfg): which basis codes an expression the takes did not show
    best. Leave one expression out (with every take it has, and whatever `unseen` also leaves out): each
    expression is coded by each candidate made from the other expressions' takes only. The candidates: the
    unsoftened shell; the shell softened along the takes at each s in `softenings`, and along their mirror images
    too where the face has a mirror plane (modes.softening_mirrored), with cfg's weighting; and, with `generic`,
    the generic basis (Laplace-Beltrami eigenfunctions, modes.basis laplace-beltrami) alone and after each count
    in `learned` of the takes' principal directions (modes.learned_directions). Each candidate's error at each k is
    the median over the held-out expressions (each the mean of its takes). Only a candidate at or below the generic
    basis at every k, in that median and on at least `wins_needed` of the held-out expressions (a sign test: a basis
    no better than the generic one would win so often by chance at most CHANCE of the time), may be chosen (the
    generic basis always may), and of those the one of least mean over ks: so
    with few or unrelated expressions the product codes no worse than the generic basis, and a fitted basis is
    kept where the takes show it is better. Without `generic`, the softened shells against the unsoftened one, as
    before (the pair of least error kept when it beats the unsoftened shell); without `shell` (and with
    `generic`), the generic candidates alone.
    `unseen(expression)`: a mask over the takes, those a candidate may learn from when that expression is held out
    (default: every other expression's; the kit's benchmark also leaves out what shares a kit shape with it).
    (The configuration of the chosen basis, and the trial's report.)"""
    say = log or (lambda message: None)
    areas = vertex_areas(vertices, faces)
    names = sorted(set(expressions), key=list(expressions).index)
    if not len(softenings) and not generic:
        return cfg, {}
    plain_cfg = copy.deepcopy(cfg)
    plain_cfg["modes"].update(softening=0.0, basis="shell", learned_directions=0)
    if len(names) < 2 or (generic and len(names) < MIN_EXPRESSIONS):
        if not generic:
            return cfg, {}
        # Too few to hold out: no estimate says a fitted basis would code a new expression better.
        out = copy.deepcopy(plain_cfg)
        out["modes"].update(basis="laplace-beltrami", softening_mirrored=False)
        return out, {"chosen": "generic", "basis": "laplace-beltrami", "softening": None, "mirrored": False,
                     "learned_directions": 0, "weighting": cfg["modes"]["softening_weighting"], "without": {},
                     "held_out": {}, "reference": {}, "expressions": len(names), "candidates": {}, "wins": {},
                     "wins_needed": None,
                     "regime": f"{len(names)} expression{'s' if len(names) > 1 else ''}: too few to hold out (a "
                               f"fitted basis needs {MIN_EXPRESSIONS}), so no estimate of a fitted basis on a new "
                               "one; the generic basis is used"}
    fields, valid = np.asarray(fields, float), np.asarray(valid, bool)
    training = unseen or (lambda e: np.ones(len(fields), bool))
    fmt = lambda m: ", ".join(f"k={kk} {100 * e:.1f} %" for kk, e in zip(ks, m))
    candidates = {}  # label: (modes keys, errors (takes, len(ks)))
    if generic:
        S, M = laplace_beltrami_basis(vertices, faces, max(ks), "dirichlet")
        candidates["generic"] = ({"basis": "laplace-beltrami", "learned_directions": 0},
                                 errors_by_order(S, M, fields, valid, areas, ks)[0])
        for p, errors in learned_reference_held_out(S, areas, fields, valid, expressions, training, learned,
                                                    ks).items():
            candidates[f"generic after {p} learned directions"] = (
                {"basis": "laplace-beltrami", "learned_directions": int(p)}, errors)
    if shell or not generic:
        # The softenings' Rayleigh-Ritz needs a subspace larger than the modes kept; the plain shell alone does not.
        natural = fem.build_modal_basis(vertices, faces, plain_cfg, solver="scipy", n_modes=(
            cfg["modes"]["softening_subspace_modes"] or 3 * n_modes) if len(softenings) else n_modes)
        plain = errors_by_order(natural.shapes[:n_modes], natural.mass_translational, fields, valid, areas, ks)[0]
        candidates["shell"] = ({"basis": "shell", "softening": 0.0}, plain)
    if len(softenings) and "shell" in candidates:
        model = shell_model.ShellModel.from_config(vertices, faces, plain_cfg)
        K, M = model.assemble()
        mirrors = {False: None}
        try:
            mirrors[True] = model.mirror_plane()
        except ValueError as exc:
            say(f"  no mirrored softening tried: {exc}")
        for mirrored, plane in mirrors.items():
            held = softened_held_out(natural, K, M, fields, valid, expressions, training,
                                     [float(x) for x in softenings], ks,
                                     held=model.held_dofs(),
                                     weighting=cfg["modes"]["softening_weighting"], mirror=plane)
            for x, errors in held.items():
                candidates[f"shell softened {x:g}" + (", mirrored" if mirrored else "")] = (
                    {"basis": "shell", "softening": x, "softening_mirrored": mirrored}, errors)
    # Each candidate's error per held-out expression (E, len(ks)), and its median over them.
    by_expression = {label: _per_expression(errors, expressions)[1] for label, (_, errors) in candidates.items()}
    medians = {label: np.median(e, axis=0) for label, e in by_expression.items()}
    reference = medians.get("generic")
    # On how many held-out expressions each candidate codes at or below the generic basis, at each k.
    wins = ({label: np.sum(e <= by_expression["generic"], axis=0) for label, e in by_expression.items()}
            if generic else {})
    needed = wins_needed(len(names))
    for label, m in medians.items():
        say(f"  {label}, each expression held out: {fmt(m)}" + (
            f"; at or below the generic basis on {'/'.join(map(str, wins[label]))} of {len(names)}"
            if generic and label != "generic" else ""))
    if generic:
        # At or below the generic basis at every k: in the median over the held-out expressions, and on enough of
        # them that luck is an unlikely cause (a candidate is the best of about twenty, and with few expressions a
        # median is one or two folds: on eight unrelated ones "more than half" chose a basis that then lost).
        eligible = [label for label, m in medians.items()
                    if label == "generic" or (np.all(m <= reference) and np.all(wins[label] >= needed))]
    else:  # the softened shells against the unsoftened one
        eligible = list(medians)
    first = "generic" if generic else "shell"
    chosen = min(eligible, key=lambda label: (float(medians[label].mean()), label != first))
    keys = candidates[chosen][0]
    out = copy.deepcopy(plain_cfg)
    out["modes"].update(keys)
    out["modes"]["softening_mirrored"] = bool(keys.get("softening_mirrored", False))
    as_dict = lambda m: {kk: float(e) for kk, e in zip(ks, m)}
    report = {"chosen": chosen, "basis": out["modes"]["basis"],
              "softening": out["modes"]["softening"] or None, "weighting": cfg["modes"]["softening_weighting"],
              "mirrored": out["modes"]["softening_mirrored"], "learned_directions": out["modes"]["learned_directions"],
              "without": as_dict(medians["shell"]) if "shell" in medians else {},
              "held_out": as_dict(medians[chosen]),
              "reference": as_dict(reference) if reference is not None else {},
              "expressions": len(names), "candidates": {label: as_dict(m) for label, m in medians.items()},
              "wins": {label: {kk: int(w) for kk, w in zip(ks, c)} for label, c in wins.items() if label != "generic"},
              "wins_needed": needed if generic else None}
    report["regime"] = regime(report)
    say(f"  chosen: {chosen} ({report['regime']})")
    return out, report


def regime(trial: dict) -> str:
    """What the basis trial says of the actor's takes, in one line."""
    if not trial.get("reference"):
        return f"{trial['expressions']} expressions; no generic reference tried"
    ks = list(trial["held_out"])
    k = min(ks, key=lambda kk: abs(kk - 50))
    ours, ref = trial["held_out"][k], trial["reference"][k]
    if trial["basis"] == "laplace-beltrami" and not trial["learned_directions"]:
        return (f"{trial['expressions']} expressions are too few or too unlike one another for a fitted basis to "
                f"code a new one better than the generic basis ({100 * ref:.1f} % at k={k}, held out): the generic "
                "basis is used")
    return (f"{trial['expressions']} expressions: a new expression is expected at {100 * ours:.1f} % at k={k} "
            f"against the generic basis' {100 * ref:.1f} % (held out)")


def _fit_stiffness_map(vertices, faces, fields, valid, expressions, cfg, basis, ks, n_modes, areas, exponents,
                       groups, map_k, say):
    """fit_model's stiffness map trial on the searched model (cfg, its `basis`): (the configuration, with the map
    when it won, and the trial's report)."""
    names = sorted(set(expressions), key=list(expressions).index)
    if not len(exponents) or len(names) < 2:
        return cfg, {}
    groups = min(int(groups), len(names))
    group_of = {name: i % groups for i, name in enumerate(names)}  # by order of appearance: reproducible
    labels = np.array([group_of[e] for e in expressions])
    k = int(map_k or ks[(len(ks) - 1) // 2])
    fields, valid = np.asarray(fields, float), np.asarray(valid, bool)
    plain = errors_by_order(basis.shapes, basis.mass_translational, fields, valid, areas, ks)[0]
    objective = lambda errors: float(_per_expression(errors, expressions)[1].mean())
    medians = lambda errors: {kk: float(np.median(errors[:, j])) for j, kk in enumerate(ks)}
    chosen, chosen_objective, chosen_errors = None, objective(plain), plain
    for exponent in exponents:
        held = stiffness_map_held_out(vertices, faces, fields, valid, labels, cfg, basis, ks, n_modes, k, exponent)
        say(f"  stiffness map, exponent {exponent:g}, residual at k={k}, {groups} groups of expressions held out: "
            + ", ".join(f"k={kk} {100 * e:.1f} %" for kk, e in medians(held).items())
            + " (without: " + ", ".join(f"k={kk} {100 * e:.1f} %" for kk, e in medians(plain).items()) + ")")
        if objective(held) < chosen_objective:
            chosen, chosen_objective, chosen_errors = float(exponent), objective(held), held
    report = {"exponent": chosen, "residual_k": k, "groups": groups, "without": medians(plain),
              "held_out": medians(chosen_errors)}
    if chosen is None:
        return cfg, report
    factor = stiffness_map(vertices, faces, basis, fields, valid, k, chosen)
    return with_stiffness_map(cfg, vertices, faces, factor, chosen), report


# ---------------------------------------------------------------- comparison, fragment, figure


def compare(vertices, faces, fields, valid, configs: dict, ks, n_modes=None, reference=True,
            expressions=None) -> dict:
    """Relative area-norm error (takes, len(ks)) by mode order for each labelled configuration, and the
    Laplace-Beltrami reference (Dirichlet border) at the same counts. A configuration softened along the takes
    (modes.softening) codes each expression softened along the other expressions' takes (`expressions`, one name
    per take; required then): softened along all of them, it would code them in-sample."""
    ks = list(ks)
    n_modes = n_modes or max(ks)
    areas = vertex_areas(vertices, faces)
    out = {}
    for label, cfg in configs.items():
        s = cfg["modes"]["softening"]
        if cfg["modes"]["basis"] == "laplace-beltrami":
            S, M = laplace_beltrami_basis(vertices, faces, max(ks), "dirichlet")
            p = cfg["modes"]["learned_directions"]
            if not p:
                out[label] = errors_by_order(S, M, fields, valid, areas, ks)[0]
                continue
            if expressions is None:
                raise ValueError(f"{label}: a basis learned from the takes is compared with each expression held "
                                 "out, and the takes' expressions were not given")
            out[label] = learned_reference_held_out(S, areas, fields, valid, expressions,
                                                    lambda e: np.ones(len(fields), bool), [p], ks)[p]
            continue
        if s == 0:
            out[label] = evaluate(vertices, faces, fields, valid, areas, cfg, ks, n_modes)
            continue
        if expressions is None:
            raise ValueError(f"{label}: a softened model is compared with each expression held out, and the takes' "
                             "expressions were not given")
        plain = copy.deepcopy(cfg)
        plain["modes"]["softening"] = 0.0
        natural = basis_for(vertices, faces, plain, cfg["modes"]["softening_subspace_modes"] or 3 * n_modes)
        model = shell_model.ShellModel.from_config(vertices, faces, plain)
        K, M = model.assemble()
        out[label] = softened_held_out(natural, K, M, fields, valid, expressions,
                                       lambda e: np.ones(len(fields), bool), [s], ks,
                                       held=model.held_dofs(),
                                       weighting=cfg["modes"]["softening_weighting"],
                                       mirror=model.mirror_plane() if cfg["modes"]["softening_mirrored"]
                                       else None)[s]
    if reference:
        S, M = laplace_beltrami_basis(vertices, faces, max(ks), "dirichlet")
        out["Laplace-Beltrami reference"] = errors_by_order(S, M, fields, valid, areas, ks)[0]
    return out


def fit_model_file(mesh_path, displacements_paths, out, config: dict, ks, n_modes, boundaries, max_evaluations,
                   map_exponents, softenings, figure=None, title: str | None = None, source: str | None = None,
                   log=None) -> Fit:
    """`facemodes fit-model` and the workflow's fit_model rule: the actor's FE surface and its takes (displacements
    files of that surface), the model fitted (fit_model; the `ks` at or below `n_modes`, or `n_modes` alone, as
    the modes built from it will have), written as a YAML fragment at `out`, and with `figure` the coding error
    against k of the fitted model, the configured one and the package 0.2 model beside the generic reference.
    The takes must hold at least two expressions (the fit leaves one out)."""
    from ..io.atomic import replacing_all
    from ..io.displacements import read_displacements_files
    from ..io.mesh import read_face_surface
    from ..io.modes import mesh_sha256

    say = log or (lambda message: None)
    vertices, faces = read_face_surface(mesh_path, need_border=True)
    d = read_displacements_files(displacements_paths, len(vertices), mesh_sha256(vertices, faces), str(mesh_path))
    files = ", ".join(str(p) for p in displacements_paths)
    if len(set(d.expressions)) < 2:
        raise ValueError(f"{files}: the fit leaves one expression out, so it needs takes of at least two "
                         f"expressions (has {', '.join(sorted(set(d.expressions)))})")
    ks = sorted({int(k) for k in ks if k <= n_modes}) or [int(n_modes)]
    fit = fit_model(vertices, faces, d.displacement, d.valid, d.expressions, config, ks=ks, n_modes=max(ks),
                    boundaries=tuple(boundaries), max_evaluations=max_evaluations, map_exponents=map_exponents,
                    softenings=softenings, log=say)
    # The fragment and its figure are one set: both appear, or neither (a figure that cannot be written leaves no
    # fragment behind that says it was).
    with replacing_all(*[p for p in (out, figure) if p]) as paths:
        write_fragment(paths[0], fit, source=source or f"{mesh_path}, {files}")
        if figure:
            counts = sorted(set(ks) | {k for k in (5, 10, 20, 50, 100, 200) if k <= max(ks)})
            curves = compare(vertices, faces, d.displacement, d.valid,
                             {fitted_label(fit): fit.config, "default model": config,
                              "package 0.2's model (1 mm, upper 3 mm)": apply_fragment(config, PACKAGE_0_2_MODEL)},
                             counts, n_modes=max(ks), expressions=d.expressions)
            plot_comparison(counts, curves, paths[1], note=fit.softening.get("regime"),
                            **({"title": title} if title else {}))
    say(f"wrote {out}: thickness {fit.params['thickness_mm']:.4g} mm, soft ratio {fit.params['soft_ratio']:.4g}, "
        f"soft stiffness {fit.params['soft_stiffness']:.4g}, border {fit.params['boundary']}; "
        "held-out-expression median error " + ", ".join(f"k={k} {100 * e:.1f} %" for k, e in fit.cross_validated.items())
        + (f"; stiffness map, exponent {fit.stiffness_map['exponent']:g}"
           if fit.stiffness_map.get("exponent") is not None else "")
        + (f"; basis: {fit.softening['chosen']}" if fit.softening.get("chosen") else ""))
    if fit.softening.get("regime"):
        say(fit.softening["regime"])
    if figure:
        say(f"wrote {figure}")
    return fit


def apply_fragment(config: dict, fragment: dict) -> dict:
    """The configuration with a fitted fragment's keys over it (section by section), validated."""
    merged = copy.deepcopy(config)
    for section, values in (fragment or {}).items():
        if isinstance(values, dict):
            merged.setdefault(section, {}).update(copy.deepcopy(values))
        else:
            merged[section] = copy.deepcopy(values)
    return validate_config(merged, "fitted model")


def write_fragment(path, fit: Fit, source: str = "") -> None:
    """The fitted model as a YAML configuration fragment (facemodes.io.fragment; atomic), its search summarised in
    comments."""
    errors = lambda e: ", ".join(f"k={k} {100 * v:.1f} %" for k, v in e.items())
    lines = [f"facemodes fit-model{': ' + source if source else ''}",
             f"fitted: thickness {fit.params['thickness_mm']:.4g} mm, soft region ratio "
             f"{fit.params['soft_ratio']:.4g}, soft stiffness {fit.params['soft_stiffness']:.4g}, border "
             f"{fit.params['boundary']} ({len(fit.evaluations)} models solved)",
             "leave-one-expression-out median error (area norm) by mode order: " + errors(fit.cross_validated)]
    trial = fit.stiffness_map
    if trial:
        chosen = "none" if trial["exponent"] is None else f"exponent {trial['exponent']:g}"
        lines.append(f"stiffness map: {chosen} (expressions held out in {trial['groups']} groups: "
                     f"{errors(trial['held_out'])}; without: {errors(trial['without'])})")
    trial = fit.softening
    if trial:
        chosen = trial.get("chosen") or ("none" if trial["softening"] is None else f"{trial['softening']:g}")
        lines.append(f"basis: {chosen} (each expression held out: {errors(trial['held_out'])}; the unsoftened "
                     f"shell: {errors(trial['without'])}"
                     + (f"; the generic basis: {errors(trial['reference'])}" if trial.get("reference") else "") + ")")
        if trial.get("regime"):
            lines.append(trial["regime"])
    fragment_file.write_fragment(path, fit.fragment, lines)


def fitted_label(fit: Fit) -> str:
    """The fitted model's name in a figure: softened along the takes, its curve has each expression held out."""
    modes = fit.config["modes"]
    if modes["basis"] == "laplace-beltrami":
        p = modes["learned_directions"]
        return ("chosen: the generic basis" + (f" after {p} learned directions, each expression held out" if p
                                                else " (Laplace-Beltrami)"))
    return "fitted model" + (f" (softened {modes['softening']:g}{', mirrored' if modes['softening_mirrored'] else ''}"
                             ", each expression held out)" if modes["softening"] > 0 else "")


def plot_comparison(ks, curves: dict, path, title="Coding error against the number of coordinates",
                    note: str | None = None):
    """Median relative error (area norm, the same for every model) against k, one line per basis; returns the
    (closed) Figure."""
    from ..io.figure import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, errors in curves.items():
        ax.plot(ks, 100 * np.median(np.asarray(errors), axis=0), marker="o", ms=3, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("number of coordinates k")
    ax.set_ylabel("median relative error, area norm (%)")
    ax.set_ylim(0, 105)
    import textwrap

    ax.set_title(title if not note else title + "\n" + "\n".join(textwrap.wrap(note, 95)),
                 fontsize=None if not note else 8)
    ax.grid(alpha=0.3, which="both")
    # Below the axes: a basis that codes little stays near 100 % across the plot, where any corner would cover it.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, frameon=False)
    save_figure(fig, path)
    plt.close(fig)
    return fig
