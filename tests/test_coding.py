"""Expression coding on the phantom's true displacements: projection, statistics, semantic modes, recognition."""

import numpy as np
import pytest
import scipy.sparse as sp

from facemodes import config
from facemodes.capture import expressions, face
from facemodes.coding import projection as coding
from facemodes.fem import modal_basis as fem
from facemodes.fem import shell_model
from facemodes.io.displacements import Displacements, read_displacements, write_displacements
from facemodes.io.coordinates import gather_coordinates, read_coordinates, write_coordinates
from facemodes.io.statistics import read_statistics, write_statistics

CFG = config.load()
SHAPE = face.actor_shape(1)


@pytest.fixture(scope="module")
def actor():
    v, f = face.face_mesh(1200, SHAPE)
    basis = fem.modal_basis(v, f, shell_model.ShellModel.from_config(v, f, CFG).thickness, n_modes=40)
    names, fields = [], []
    for e in expressions.EXPRESSIONS:
        for t in range(4):
            names.append(e)
            fields.append(expressions.displacement(v, e, SHAPE, actor_seed=1, take=t))
    return basis, names, np.array(fields)


def test_least_squares_equals_the_papers_inner_product_on_complete_fields(actor):
    basis, _, fields = actor
    ls = coding.project(basis.shapes, basis.mass_translational, fields)
    inner = coding.project(basis.shapes, basis.mass_translational, fields, method="inner")
    G = coding.gram(basis.shapes, basis.mass_translational)
    # They differ only by the translational Gram matrix: the identity with Kirchhoff's mass (the rotations carry
    # none), so the paper's rule is exact.
    assert np.allclose(ls.coordinates @ G, inner.coordinates, rtol=0, atol=1e-10 * np.abs(inner.coordinates).max())
    assert np.abs(G - np.eye(len(G))).max() < 1e-10
    assert np.abs(ls.coordinates - inner.coordinates).max() < 1e-9 * np.abs(ls.coordinates).max()
    # With rotary inertia the translational parts are orthonormal no more, and the rules part.
    v, f = basis.vertices, basis.faces
    # (On the thin shell of package 0.2, 1 mm with a 3 mm upper face, where rotary inertia is a small share: on a
    # thick shell its spurious rotation modes come first.)
    thin = shell_model.thickness_by_region(v, f, default_mm=1.0, upper_mm=3.0)
    mindlin = fem.modal_basis(v, f, thin, n_modes=basis.n_modes, rotary_inertia=True)
    G_mindlin = coding.gram(mindlin.shapes, mindlin.mass_translational)
    assert 1e-4 < np.abs(G_mindlin - np.eye(len(G))).max() < 0.02


def test_project_then_synthesize_reproduces_a_field_in_the_span(actor):
    basis, _, _ = actor
    c = np.random.default_rng(0).standard_normal((3, basis.n_modes))
    field = coding.synthesize(basis.shapes, c)
    p = coding.project(basis.shapes, basis.mass_translational, field)
    assert np.abs(p.coordinates - c).max() < 1e-8 * np.abs(c).max()
    assert np.abs(coding.synthesize(basis.shapes, p.coordinates) - field).max() < 1e-8 * np.abs(field).max()
    assert p.residual.max() < 1e-8


def test_masking_30_percent_of_nodes_barely_moves_a_smooth_expression(actor):
    basis, _, fields = actor
    # A smooth expression: the phantom's smile as the first 20 modes render it, plus 1 % of measurement noise.
    smooth = coding.synthesize(basis.shapes[:20], coding.project(basis.shapes[:20], basis.mass_translational,
                                                                 fields[0]).coordinates)[0]
    rng = np.random.default_rng(1)
    noisy = smooth + 0.01 * np.abs(smooth).max() * rng.standard_normal(smooth.shape)
    full = coding.project(basis.shapes, basis.mass_translational, noisy)
    valid = rng.random(len(smooth)) > 0.3
    masked = coding.project(basis.shapes, basis.mass_translational, noisy, valid=valid)
    assert abs(masked.valid_fraction[0] - 0.7) < 0.05
    change = np.linalg.norm(masked.coordinates - full.coordinates) / np.linalg.norm(full.coordinates)
    assert change < 0.02, change
    # The paper's formula counts the masked nodes as still: it is far off.
    inner = coding.project(basis.shapes, basis.mass_translational, noisy, valid=valid, method="inner")
    assert np.linalg.norm(inner.coordinates - full.coordinates) / np.linalg.norm(full.coordinates) > 0.1


def test_tikhonov_tames_a_heavily_masked_take(actor):
    basis, _, fields = actor
    # Only a patch around the nose tip was measured: 10 % of the nodes.
    distance = np.linalg.norm(basis.vertices - basis.vertices[np.argmax(basis.vertices[:, 2])], axis=1)
    valid = distance < np.quantile(distance, 0.1)
    plain = coding.project(basis.shapes, basis.mass_translational, fields[0], valid=valid)
    damped = coding.project(basis.shapes, basis.mass_translational, fields[0], valid=valid, tikhonov=1e-3)
    assert plain.condition[0] > 1e3
    assert np.linalg.norm(damped.coordinates) < np.linalg.norm(plain.coordinates)
    # Nothing measured where the modes move: still an answer, never a crash, and the condition says why.
    still = np.zeros(len(basis.vertices), bool)
    still[basis.border] = True
    blind = coding.project(basis.shapes, basis.mass_translational, fields[0], valid=still)
    assert np.all(np.isfinite(blind.coordinates)) and blind.condition[0] > 1e12


def test_the_other_takes_prior_fills_what_a_take_did_not_measure(actor):
    """The takes as the 40 modes render them, plus 1 % of measurement noise; one take measured on its upper 40 %
    only. Least squares alone lets the modes swing below; the prior of the other takes' coordinates rebuilds the
    lower face close to the take's true field there, and barely moves a complete take's coordinates."""
    basis, names, fields = actor
    M = basis.mass_translational
    fields = coding.synthesize(basis.shapes, coding.project(basis.shapes, M, fields).coordinates)
    held = 1  # the smile's second take; the prior is learned from every other take
    prior = coding.coordinate_prior(coding.project(basis.shapes, M, np.delete(fields, held, axis=0)).coordinates)
    true = fields[held]
    noisy = true + 0.01 * np.abs(true).max() * np.random.default_rng(1).standard_normal(true.shape)
    y = basis.vertices[:, 1]
    valid = y > np.quantile(y, 0.6)  # the lower 60 % of the nodes unmeasured

    def error(fit, where):
        field = coding.synthesize(basis.shapes, fit.coordinates)[0]
        areas = M.diagonal()[::3] * where
        return np.sqrt((areas * ((field - true) ** 2).sum(axis=1)).sum() / (areas * (true**2).sum(axis=1)).sum())

    plain = error(coding.project(basis.shapes, M, noisy, valid=valid), ~valid)
    filled = error(coding.project(basis.shapes, M, noisy, valid=valid, prior=prior), ~valid)
    smoothest = error(coding.project(basis.shapes, M, noisy, valid=valid, energy=coding.PRIOR_ENERGY,
                                     frequency_hz=basis.frequency_hz), ~valid)
    assert filled < 0.15 and plain > 3 * filled and filled < smoothest < plain, (filled, smoothest, plain)
    everywhere = np.ones(len(valid), bool)
    complete = error(coding.project(basis.shapes, M, noisy), everywhere)
    nudged = error(coding.project(basis.shapes, M, noisy, prior=prior), everywhere)
    assert complete < 0.01 and nudged < 0.05, (nudged, complete)
    with pytest.raises(ValueError, match="two takes or more"):
        coding.coordinate_prior(prior.mean[None])
    with pytest.raises(ValueError, match="a prior of 40 coordinates"):
        coding.project(basis.shapes[:20], M, noisy, prior=prior)
    with pytest.raises(ValueError, match="needs the frequencies of the 40 modes"):
        coding.project(basis.shapes, M, noisy, energy=0.01)


def test_statistics_and_semantic_basis(actor):
    basis, names, fields = actor
    p = coding.project(basis.shapes, basis.mass_translational, fields)
    stats = coding.expression_statistics(p.coordinates, names)
    assert stats.expressions == list(expressions.EXPRESSIONS) and list(stats.n_takes) == [4] * len(expressions.EXPRESSIONS)
    assert np.all((stats.reliability > 0.005) & (stats.reliability < 0.5))
    M = basis.mass_translational
    holes = np.zeros(fields.shape[:2], bool)
    holes[:, :40] = True  # nodes no take measured: the mean comes from the natural fit there
    order, means = coding.expression_means(fields, ~holes, names, basis.shapes, M)
    assert order == stats.expressions and means.shape == (len(order),) + fields.shape[1:]
    labels = np.array(names)
    assert np.allclose(means[0, 40:], fields[labels == order[0]].mean(axis=0)[40:])
    assert np.all(np.isfinite(means))
    S = coding.semantic_basis(means, basis.shapes, M)
    assert len(S) == basis.n_modes + len(order)  # the means lie outside the natural span, nothing is dropped
    F = S.reshape(len(S), -1)
    assert np.abs(F @ (M @ F.T) - np.eye(len(S))).max() < 1e-8
    semantic = coding.project(S, M, means).coordinates
    assert abs(semantic[0, 0]) > 0 and np.abs(semantic[0, 1:]).max() < 1e-8 * abs(semantic[0, 0])
    # Later expressions lie in the span of the semantic modes up to their own position (Gram-Schmidt order).
    assert np.abs(semantic[3, 4:]).max() < 1e-8 * np.abs(semantic[3]).max()
    # The semantic basis still spans the natural one.
    assert coding.project(S, M, basis.shapes).residual.max() < 1e-8


def test_the_semantic_error_with_each_take_held_out_is_what_a_new_take_gets(actor):
    """In-sample, a take is coded with a mean it is part of; held out, with the mean of its expression's other
    takes. Two identical takes of an expression: held out, each is coded exactly by the other's mean. A take whose
    expression has no other take: in-sample its own mean codes it exactly, held out the basis has never seen it."""
    basis, names, fields = actor
    M = basis.mass_translational
    first = [names.index(e) for e in expressions.EXPRESSIONS]
    twice = np.array([fields[i] for i in first[:-1] for _ in range(2)] + [fields[first[-1]]])
    takes = [f"{names[i]}/take{j}" for i in first[:-1] for j in (1, 2)] + [f"{names[first[-1]]}/take1"]
    valid = np.ones(twice.shape[:2], bool)
    valid[:, :30] = False  # every take misses some nodes, as a tracked take does
    E = len(expressions.EXPRESSIONS)
    stats_in = coding.project(basis.shapes, M, twice, valid).coordinates
    _, _, (ks, natural, coded, held_out) = coding.actor_summary(basis.shapes, M, stats_in, takes, twice, valid)
    assert E in ks and ks[-1] == basis.n_modes
    at = list(ks).index(E)
    assert held_out.shape == coded.shape == natural.shape == (len(takes), len(ks))
    assert held_out[:-1, at].max() < 1e-6 and coded[:, at].max() < 1e-6
    assert held_out[-1, at] > 0.3  # in-sample 0: the in-sample figure would hide that it was never seen
    assert np.all(held_out >= coded - 1e-9)
    lines = coding.summary_lines(ks, E, natural, coded, held_out)
    assert len(lines) == 3 and f"at k = {E}" in lines[1] and "held out" in lines[1]


def test_nested_errors_are_the_truncation_errors_of_project(actor):
    basis, _, fields = actor
    M = basis.mass_translational
    rng = np.random.default_rng(3)
    ks = np.array([1, 2, 5, 13, 40])
    for t in (0, 7):
        valid = rng.random(len(basis.vertices)) > 0.1
        # A basis that is not mass-orthonormal on the valid nodes (the modes in reverse, scaled).
        shapes = basis.shapes[::-1] * rng.uniform(0.5, 2.0, basis.n_modes)[:, None, None]
        fast = coding.nested_errors(shapes, M, fields[t], valid, ks)
        _, slow = coding.truncation_error(shapes, M, fields[t][None], valid[None], ks)
        assert np.allclose(fast, slow[0], rtol=1e-9, atol=1e-12), (fast, slow)
    # Vectors the valid nodes do not see (zero there): project's minimum-norm fit, the same errors.
    blind = basis.shapes.copy()
    blind[3] = 0.0
    blind[3, :40] = 1.0
    valid = np.ones(len(basis.vertices), bool)
    valid[:40] = False
    fast = coding.nested_errors(blind, M, fields[0], valid, ks)
    assert np.allclose(fast, coding.truncation_error(blind, M, fields[0][None], valid[None], ks)[1][0], atol=1e-9)


def test_leave_one_take_out_recognition(actor):
    basis, names, fields = actor
    p = coding.project(basis.shapes, basis.mass_translational, fields)
    accuracy, confusion, order = coding.leave_one_take_out(p.coordinates, names)
    assert accuracy >= 0.95, confusion
    assert confusion.sum() == len(names) and order == list(expressions.EXPRESSIONS)


def test_displacements_file_round_trips_and_checks_the_mesh(tmp_path, actor):
    basis, names, fields = actor
    valid = np.ones(fields.shape[:2], bool)
    valid[0, :5] = False
    takes = [f"{n}/take{i % 4 + 1}" for i, n in enumerate(names)]
    write_displacements(tmp_path / "d.h5", Displacements(fields, valid, takes))
    back = read_displacements(tmp_path / "d.h5", n_vertices=len(basis.vertices))
    assert back.takes == takes and np.array_equal(back.valid, valid)
    assert np.array_equal(back.displacement[1], fields[1]) and np.all(back.displacement[0, :5] == 0)
    assert back.expressions[:4] == ["smile"] * 4
    with pytest.raises(ValueError, match="d.h5.*1200 vertices per take.*999"):
        read_displacements(tmp_path / "d.h5", n_vertices=999)


def test_cli_projects_and_synthesizes(tmp_path, actor):
    from facemodes.cli import main
    from facemodes.io.mesh import read_triangles
    from facemodes.io.modes import write_modes

    basis, names, _ = actor
    write_modes(tmp_path / "modes.h5", basis)
    c = np.random.default_rng(3).standard_normal((2, basis.n_modes))
    fields = coding.synthesize(basis.shapes, c)
    write_displacements(tmp_path / "d.h5", Displacements(fields, True, ["smile/take1", "sad/take1"]))
    assert main(["project", str(tmp_path / "modes.h5"), str(tmp_path / "d.h5"), "--out", str(tmp_path / "c.h5")]) == 0
    p, takes = read_coordinates(tmp_path / "c.h5")
    assert takes == ["smile/take1", "sad/take1"] and np.allclose(p.coordinates, c, atol=1e-8)
    assert main(["synthesize", str(tmp_path / "modes.h5"), str(tmp_path / "c.h5"), "--take", "sad/take1",
                 "--out", str(tmp_path / "sad.ply")]) == 0
    v, _ = read_triangles(tmp_path / "sad.ply")
    assert np.allclose(v, basis.vertices + fields[1], atol=1e-5)
    assert main(["synthesize", str(tmp_path / "modes.h5"), str(tmp_path / "c.h5"), "--take", "angry",
                 "--out", str(tmp_path / "x.ply")]) == 2


def test_statistics_files_round_trip(tmp_path, actor):
    basis, names, fields = actor
    stats = coding.expression_statistics(coding.project(basis.shapes, basis.mass_translational, fields).coordinates,
                                         names)
    write_statistics(tmp_path / "s.h5", tmp_path / "s.csv", stats, basis.frequency_hz)
    back = read_statistics(tmp_path / "s.h5")
    assert back.expressions == stats.expressions
    for name in ("n_takes", "mean", "std", "reliability"):
        assert np.array_equal(getattr(back, name), getattr(stats, name))
    assert len((tmp_path / "s.csv").read_text().splitlines()) == 1 + len(stats.expressions) * basis.n_modes


def test_per_take_coordinates_gather_into_the_actors_file(tmp_path):
    rng = np.random.default_rng(3)
    n, k = 40, 5
    M = sp.diags(rng.uniform(0.5, 1.5, 3 * n), format="csr")
    shapes = rng.standard_normal((k, n, 3))
    fields = rng.standard_normal((3, n, 3))
    whole = coding.project(shapes, M, fields)
    paths = []
    for t in range(3):
        paths.append(tmp_path / f"take{t}.h5")
        write_coordinates(paths[-1], coding.project(shapes, M, fields[t]), [f"smile/take{t}"], np.arange(k))
    joined, takes, hz = gather_coordinates(paths)
    assert takes == ["smile/take0", "smile/take1", "smile/take2"]
    assert np.allclose(joined.coordinates, whole.coordinates, rtol=1e-12, atol=1e-12)
    assert np.allclose(joined.residual, whole.residual) and np.array_equal(hz, np.arange(k))
    write_coordinates(tmp_path / "other.h5", coding.project(shapes[:4], M, fields[0]), ["sad/take1"])
    with pytest.raises(ValueError, match="other.h5: coordinates in another basis"):
        gather_coordinates(paths + [tmp_path / "other.h5"])
