"""The generic basis (modes.basis laplace-beltrami, alone or after learned directions) as a modes file every stage
reads, and fit-model's basis trial, which falls back on it when the takes cannot do better."""

from pathlib import Path

import numpy as np
import pytest

from facemodes import config
from facemodes.capture import face
from facemodes.coding import model_fit, projection as coding
from facemodes.fem import laplace_beltrami, modal_basis as fem
from facemodes.io.mesh import border_vertices
from facemodes.io.modes import read_modes

KIT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" / "face.npz"


def _on_disk(tmp_path, fields, names):
    from facemodes.io.displacements import Displacements, write_displacements
    from facemodes.io.mesh import write_surface

    v, f = face.face_mesh(400, face.actor_shape(1))
    write_surface(tmp_path / "face.ply", v, f)
    takes = [f"{e}/take{i + 1}" for i, e in enumerate(names)]
    write_displacements(tmp_path / "d.h5", Displacements(fields(v), np.ones((len(names), len(v)), bool), takes))
    return v, f


def test_the_generic_basis_is_a_modes_file_that_projection_and_info_read(tmp_path, capsys):
    from facemodes import cli

    v, f = _on_disk(tmp_path, lambda v: np.zeros((1, len(v), 3)), ["smile"])
    out = tmp_path / "lb.h5"
    assert cli.main(["modes", str(tmp_path / "face.ply"), "--out", str(out), "--n-modes", "30", "--basis",
                     "laplace-beltrami"]) == 0
    basis = read_modes(out)
    assert basis.provenance["basis"] == "laplace-beltrami" and basis.rotations is None
    # Area-orthonormal, zero on the border, the membrane's frequencies ascending.
    assert np.abs(coding.gram(basis.shapes, basis.mass_translational) - np.eye(30)).max() < 1e-8
    assert np.all(basis.shapes[:, border_vertices(f)] == 0.0)
    assert np.all(np.diff(basis.frequency_hz) >= -1e-12) and basis.frequency_hz[0] > 0
    assert np.allclose(basis.mass_translational.diagonal(), np.repeat(laplace_beltrami.vertex_areas(v, f), 3))
    # Each eigenfunction's frequency is its Rayleigh quotient in the cotangent Laplacian.
    L = laplace_beltrami.cotangent_laplacian(v, f)
    phi = basis.shapes[0][:, 0] + basis.shapes[0][:, 1] + basis.shapes[0][:, 2]
    assert np.isclose(np.sqrt(phi @ L @ phi) / (2 * np.pi), basis.frequency_hz[0], rtol=1e-6)
    # It codes a smooth field as the reference does (the same span).
    S, M = model_fit.laplace_beltrami_basis(v, f, 30)
    field = np.stack([np.sin(v[:, 0] / 40), np.cos(v[:, 1] / 50), 0 * v[:, 2]], axis=1) * (S[0][:, :1] != 0)
    areas, ok = model_fit.vertex_areas(v, f), np.ones((1, len(v)), bool)
    ours = model_fit.errors_by_order(basis.shapes, basis.mass_translational, field[None], ok, areas, [30])[0]
    ref = model_fit.errors_by_order(S, M, field[None], ok, areas, [30])[0]
    assert 0.0 < ours[0, 0] < 1.0 and np.isclose(ours, ref, atol=1e-9).all()
    capsys.readouterr()
    assert cli.main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Laplace-Beltrami eigenfunctions" in text and "thickness" not in text
    # The projection door reads it like a shell's modes.
    coords = tmp_path / "c.h5"
    assert cli.main(["project", str(out), str(tmp_path / "d.h5"), "--out", str(coords)]) == 0


def test_learned_directions_come_first_need_the_takes_and_no_shell(tmp_path, capsys):
    from facemodes import cli

    S_far = lambda v: model_fit.laplace_beltrami_basis(v, face.face_mesh(400, face.actor_shape(1))[1], 60)[0]
    fields = lambda v: np.stack([S_far(v)[50], 2.0 * S_far(v)[55], S_far(v)[50] - S_far(v)[55]])  # rank 2
    v, f = _on_disk(tmp_path, fields, ["a", "b", "c"])
    out = tmp_path / "learned.h5"
    assert cli.main(["modes", str(tmp_path / "face.ply"), "--out", str(out), "--n-modes", "20", "--basis",
                     "laplace-beltrami", "--learned-directions", "5", "--displacements", str(tmp_path / "d.h5")]) == 0
    basis = read_modes(out)
    assert basis.provenance["learned_directions"] == 2  # the takes span two directions
    assert np.abs(coding.gram(basis.shapes, basis.mass_translational) - np.eye(20)).max() < 1e-8
    # Their two directions come first: two numbers code every take, which 20 eigenfunctions alone do not.
    areas = model_fit.vertex_areas(v, f)
    F, ok = fields(v), np.ones((3, len(v)), bool)
    two = model_fit.errors_by_order(basis.shapes, basis.mass_translational, F, ok, areas, [2])[0]
    S, M = model_fit.laplace_beltrami_basis(v, f, 20)
    plain = model_fit.errors_by_order(S, M, F, ok, areas, [20])[0]
    assert two.max() < 1e-8 and plain.min() > 0.9
    # What the basis cannot be made of: a one-line error, no file.
    for extra, words in ((["--basis", "laplace-beltrami", "--learned-directions", "3"], "no takes were given"),
                         (["--learned-directions", "3", "--displacements", str(tmp_path / "d.h5")],
                          "not the shell's modes"),
                         (["--basis", "laplace-beltrami", "--solver", "calculix"], "no shell for calculix"),
                         (["--basis", "laplace-beltrami", "--softening", "0.9", "--displacements",
                           str(tmp_path / "d.h5")], "a softening is the shell's")):
        capsys.readouterr()
        assert cli.main(["modes", str(tmp_path / "face.ply"), "--out", str(tmp_path / "x.h5"), *extra]) == 2, extra
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / "x.h5").exists()


def _trial_case(shared: float, seed=0):
    """Six expressions of two takes on a 500-node face: each its own bump somewhere on the face, plus `shared`
    times one motion every expression has (a lower-face sweep), as expressions of one face share the jaw."""
    shape = face.actor_shape(1)
    v, f = face.face_mesh(500, shape)
    rng = np.random.default_rng(seed)
    S, _ = model_fit.laplace_beltrami_basis(v, f, 90)
    common = S[60] + S[70] + S[80]  # fine motion, outside what the first numbers of the generic basis hold
    common /= np.abs(common).max()
    names, fields = [], []
    for e in range(6):
        c, w = v[rng.integers(len(v))], rng.uniform(15, 25)
        bump = np.exp(-((v - c) ** 2).sum(axis=1) / (2 * w * w))[:, None] * rng.normal(0, 1, 3)
        for t in range(2):
            names.append(f"e{e}")
            fields.append(bump * rng.uniform(0.8, 1.2) + shared * rng.uniform(0.8, 1.2) * common)
    return v, f, names, np.array(fields)


@pytest.mark.parametrize("shared", [0.0, 3.0])
def test_the_basis_trial_keeps_a_learned_basis_only_where_it_beats_the_generic_one(shared):
    """With nothing shared, whatever the trial chooses is at or below the generic basis at every k on its
    held-out expressions, and it is the generic basis or one no worse; with a motion every expression shares, a
    basis made from the takes codes the held-out expressions better than the generic one and is chosen."""
    v, f, names, fields = _trial_case(shared)
    valid = np.ones(fields.shape[:2], bool)
    ks = (5, 10, 20)
    cfg, trial = model_fit.fit_softening(v, f, fields, valid, names, config.load(), ks, 20, softenings=(0.99,))
    assert set(trial["candidates"]) >= {"generic", "shell", "shell softened 0.99", "generic after 5 learned directions"}
    held, ref = trial["held_out"], trial["reference"]
    assert all(held[k] <= ref[k] for k in ks), trial
    assert trial["reference"] == trial["candidates"]["generic"]
    if shared:
        assert trial["chosen"] != "generic" and held[10] < 0.8 * ref[10], trial
        # Chosen on enough of the six held-out expressions at every k to pass the sign test (5 of 6).
        assert trial["wins_needed"] == 5 and min(trial["wins"][trial["chosen"]].values()) >= 5, trial["wins"]
        assert "expected at" in trial["regime"]
    else:
        # Unrelated bumps: what the takes teach does not code a new bump, and the fallback is the generic basis.
        assert trial["chosen"] == "generic", trial
        assert "too few or too unlike" in trial["regime"]
    # The configuration says what was chosen; built from it, the basis is what the trial measured.
    assert cfg["modes"]["basis"] == trial["basis"]
    assert cfg["modes"]["learned_directions"] == trial["learned_directions"]
    assert cfg["modes"]["softening"] == (trial["softening"] or 0.0)


def test_the_trials_sign_test_asks_the_fewest_wins_a_coin_reaches_at_most_a_quarter_of_the_time():
    from math import comb

    at_least = lambda m, n: sum(comb(n, i) for i in range(m, n + 1)) / 2**n
    for n in range(3, 62):
        m = model_fit.wins_needed(n)
        assert at_least(m, n) <= model_fit.CHANCE < at_least(m - 1, n), n
    assert [model_fit.wins_needed(n) for n in (3, 4, 7, 8)] == [3, 4, 5, 6]  # more than half: 2, 3, 4, 5


def test_one_or_two_expressions_get_the_generic_basis():
    v, f, names, fields = _trial_case(3.0)
    for kept in (["e0"], ["e0", "e1"]):
        some = np.isin(names, kept)
        cfg, trial = model_fit.fit_softening(v, f, fields[some], np.ones((some.sum(), len(v)), bool),
                                             list(np.array(names)[some]), config.load(), (5, 10), 10)
        assert cfg["modes"]["basis"] == "laplace-beltrami" and trial["chosen"] == "generic"
        assert "too few to hold out" in trial["regime"]


@pytest.mark.slow  # about a minute: the kit's fields on 1,500 nodes, the generic candidates' trial eight times
@pytest.mark.skipif(not KIT.is_file(), reason="the ICT-FaceKit data (../shared/data) is absent")
def test_few_whole_expressions_are_never_coded_worse_than_by_the_generic_basis():
    """The issue's eight-combination case on 1,500 nodes (bench/few_expressions.py --nodes 1500): each held out with
    its takes, the basis trial on the other seven chooses; the median over the eight at 20, 50 and 200 numbers is at
    or below the generic basis'. The trial here weighs the generic basis alone and after learned directions; the
    shells fit-model adds (unsoftened, softened) cost far more and were chosen for none of the eight (python
    bench/few_expressions.py prints the full trial's choices)."""
    from facemodes.surface import facekit

    kit = facekit.fe_fields(KIT, target_nodes=1500, takes=3, singles=False)
    labels = np.array(kit.expressions)
    ks = (20, 50, 200)
    areas = model_fit.vertex_areas(kit.vertices, kit.faces)
    S, M = model_fit.laplace_beltrami_basis(kit.vertices, kit.faces, max(ks))
    chosen, generic = [], []
    base = config.load()
    for e in facekit.COMBINATIONS:
        train, test = labels != e, labels == e
        cfg, _ = model_fit.fit_softening(kit.vertices, kit.faces, kit.displacement[train], kit.valid[train],
                                         list(labels[train]), base, ks, max(ks), softenings=(), shell=False)
        still = np.where(kit.valid[train][..., None], kit.displacement[train], 0.0)
        basis = fem.build_modal_basis(kit.vertices, kit.faces, cfg, n_modes=max(ks), solver="scipy",
                                      deformations=still if fem.needs_takes(cfg) else None)
        chosen.append(model_fit.errors_by_order(basis.shapes, basis.mass_translational, kit.displacement[test],
                                                kit.valid[test], areas, ks)[0].mean(axis=0))
        generic.append(model_fit.errors_by_order(S, M, kit.displacement[test], kit.valid[test], areas,
                                                 ks)[0].mean(axis=0))
    ours, ref = np.median(chosen, axis=0), np.median(generic, axis=0)
    assert np.all(ours <= ref + 1e-9), (ours, ref)
