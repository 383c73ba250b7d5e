"""The model options that matter for coding (thickness field, bending factor, border per part, rigid-body modes),
the model-independent coding error, and the model fit."""

from pathlib import Path

import numpy as np
import pytest

from facemodes import config
from facemodes.capture import expressions, face
from facemodes.coding import projection as coding, model_fit
from facemodes.fem import modal_basis as fem
from facemodes.fem import shell as shell_element, shell_model
from facemodes.io.mesh import border_vertices, face_areas, structured_plate
from facemodes.io.modes import read_modes, write_modes
from facemodes.io.fragment import read_fragment

DEFAULT = shell_model.Material()  # the default material, which the decks and models below use

KIT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" / "face.npz"


def test_free_plate_has_six_exact_rigid_body_modes_at_zero_hz():
    v, f = structured_plate(100.0, 60.0, 10, 6)
    v[:, 2] = 3e-3 * (v[:, 0] - 50) ** 2  # curved: rotations and translations all couple
    basis = fem.modal_basis(v, f, 2.0, n_modes=12, boundary="free")
    assert np.all(basis.frequency_hz[:6] == 0.0) and basis.frequency_hz[6] > 1.0
    assert basis.provenance["rigid_body_modes"] == 6
    K, M = shell_model.assemble(v, f, np.full(len(f), 2.0))
    Q = np.concatenate([basis.shapes, basis.rotations], axis=2).reshape(12, -1)
    # The six carry no strain energy; the whole basis is mass-orthonormal over all DOFs.
    strain = np.einsum("ki,ki->k", Q, (K @ Q.T).T)
    assert np.all(np.abs(strain[:6]) < 1e-9 * strain[6])
    assert np.abs(Q @ M @ Q.T - np.eye(12)).max() < 1e-8
    # Their translations span every rigid motion: a rotation about any axis is coded exactly.
    x = v - v.mean(axis=0)
    field = np.cross([0.3, -0.5, 0.8], x) + [1.0, 2.0, -0.5]
    p = coding.project(basis.shapes[:6], basis.mass_translational, field)
    assert p.residual[0] < 1e-10


def test_mixed_border_is_clamped_exactly_where_asked():
    v, f = face.face_mesh(600)
    border = border_vertices(f)
    kinds = shell_model.border_conditions(v, border, "mixed", {"upper": "clamped", "lower": "free",
                                                       "below_nose_tip_mm": 20.0})
    height = v[border, 1] - v[np.argmax(v[:, 2]), 1]
    assert np.array_equal(kinds == "free", height < -20.0)
    assert 5 < (kinds == "free").sum() < len(border) - 5
    basis = fem.modal_basis(v, f, 5.0, n_modes=15, boundary=kinds, border=border)
    clamped, free = border[kinds == "clamped"], border[kinds == "free"]
    # Clamped: no translation, no rotation, in any mode; the free part of the border moves.
    assert np.all(basis.shapes[:, clamped] == 0.0) and np.all(basis.rotations[:, clamped] == 0.0)
    assert np.abs(basis.shapes[:, free]).max() > 0.1 * np.abs(basis.shapes).max()
    assert basis.provenance["boundary"] == "mixed" and basis.provenance["rigid_body_modes"] == 0
    assert basis.provenance["border_clamped_nodes"] == len(clamped)
    assert basis.provenance["border_free_nodes"] == len(free)


def test_mixed_border_from_config_and_in_the_calculix_deck(tmp_path):
    v, f = face.face_mesh(400)
    cfg = config.validate({"modes": {"boundary": "mixed", "mixed": {"lower": "pinned"}}})
    kinds = shell_model.ShellModel.from_config(v, f, cfg).boundary
    assert set(kinds) == {"clamped", "pinned"}
    fem.write_calculix_deck(tmp_path / "m.inp", v, f, cfg, n_modes=5)
    text = (tmp_path / "m.inp").read_text()
    assert "NCLAMPED, 1, 6" in text and "NPINNED, 1, 3" in text


def test_bending_factor_is_the_equivalent_section():
    # f times the bending stiffness = thickness h sqrt(f), E and rho / sqrt(f): the same frequencies.
    v, f = structured_plate(100.0, 80.0, 10, 8)
    v[:, 2] = 4e-3 * (v[:, 0] - 50) ** 2
    a = fem.modal_basis(v, f, 2.0, n_modes=8, bending_factor=9.0)
    b = fem.modal_basis(v, f, 6.0, n_modes=8,
                        material=shell_model.Material(E_mpa=DEFAULT.E_mpa / 3, rho_t_per_mm3=DEFAULT.rho_t_per_mm3 / 3))
    assert np.allclose(a.frequency_hz, b.frequency_hz, rtol=1e-8)
    assert a.provenance["bending_factor"] == 9.0


def test_thickness_regions_blend_smoothly():
    v, f = face.face_mesh(800)
    t = shell_model.thickness_by_region(v, f, default_mm=40.0, regions=[
        {"thickness_mm": 4.0, "radius_mm": 30.0, "transition_mm": 20.0, "below_nose_tip_mm": 30.0}])
    centre = v[np.argmax(v[:, 2])] - [0, 30.0, 0]
    r = np.linalg.norm(v[f].mean(axis=1) - centre, axis=1)
    assert np.all(t[r < 20] == 4.0) and np.all(t[r > 40] == 40.0)
    ramp = (r > 22) & (r < 38)
    assert ramp.any() and np.all((t[ramp] > 4.0) & (t[ramp] < 40.0))
    order = np.argsort(r[ramp])
    assert np.all(np.diff(t[ramp][order]) >= -1e-9)  # monotone from the centre out


def test_area_error_does_not_depend_on_the_model_mass():
    v, f = face.face_mesh(500)
    areas = model_fit.vertex_areas(v, f)
    assert np.isclose(areas.sum(), face_areas(v, f).sum())
    rng = np.random.default_rng(1)
    fields = rng.standard_normal((2, len(v), 3))
    valid = np.ones((2, len(v)), bool)
    rel, rms = model_fit.area_errors(fields, 0.5 * fields, valid, areas)
    assert np.allclose(rel, 0.5)
    assert np.allclose(rms, 0.5 * np.sqrt(np.einsum("n,tnc->t", areas, fields**2) / areas.sum()))


def _phantom_takes(v, shape, takes=2):
    names, fields = [], []
    for e in expressions.EXPRESSIONS[:4]:
        for t in range(takes):
            names.append(e)
            fields.append(expressions.displacement(v, e, shape, actor_seed=1, take=t))
    return names, np.array(fields)


def test_fitted_thickness_is_within_its_bounds_and_recorded_in_the_modes_file(tmp_path):
    shape = face.actor_shape(1)
    v, f = face.face_mesh(500, shape)
    names, fields = _phantom_takes(v, shape)
    valid = np.ones(fields.shape[:2], bool)
    fit = model_fit.fit_model(v, f, fields, valid, names, config.load(), ks=(10, 30), n_modes=30,
                              boundaries=("clamped",), max_evaluations=6)
    lo, hi = model_fit.PARAMETERS["thickness_mm"]
    assert lo <= fit.params["thickness_mm"] <= hi
    rlo, rhi = model_fit.PARAMETERS["soft_ratio"]
    assert rlo <= fit.params["soft_ratio"] <= rhi
    assert len(fit.evaluations) <= 6 and set(fit.cross_validated) == {10, 30}
    # The best evaluated model is the one chosen.
    assert fit.evaluations and min(e.objective for e in fit.evaluations) == min(
        e.objective for e in fit.evaluations if e.params == fit.params)
    # The fragment is a valid configuration on its own, and its thickness is what the modes file records.
    cfg = config.validate(fit.fragment)
    basis = fem.build_modal_basis(v, f, cfg, n_modes=10, solver="scipy", deformations=fields)
    write_modes(tmp_path / "m.h5", basis)
    back = read_modes(tmp_path / "m.h5")
    thick = back.thickness
    assert np.isclose(thick.max(), fit.params["thickness_mm"])
    assert thick.min() >= fit.params["thickness_mm"] * fit.params["soft_ratio"] - 1e-9
    assert np.isclose(back.provenance["thickness_max_mm"], thick.max())
    assert np.isclose(back.provenance["thickness_min_mm"], thick.min())
    assert back.provenance["boundary"] == fit.fragment["modes"]["boundary"]
    # The softening the fit chose (or 0: none won with expressions held out) is what the file records.
    assert back.provenance["softening"] == fit.fragment["modes"]["softening"] == (fit.softening["softening"] or 0.0)


def test_laplace_beltrami_reference_is_area_orthonormal():
    v, f = face.face_mesh(400)
    for border in ("dirichlet", "neumann"):
        S, M = model_fit.laplace_beltrami_basis(v, f, 12, border)
        G = coding.gram(S, M)
        assert np.abs(G - np.eye(12)).max() < 1e-8
    S, _ = model_fit.laplace_beltrami_basis(v, f, 6, "dirichlet")
    assert np.all(S[:, border_vertices(f)] == 0.0)


def test_the_learned_reference_codes_what_the_other_expressions_span_and_nothing_more():
    v, f = face.face_mesh(400)
    S, M = model_fit.laplace_beltrami_basis(v, f, 40, "dirichlet")
    areas = model_fit.vertex_areas(v, f)
    reference, t0, t1 = S[:20], S[30], S[31]  # two motions outside the reference's span
    fields = np.array([t0, 1.2 * t0, t1, 0.8 * t1, t0 + t1])
    valid = np.ones(fields.shape[:2], bool)
    basis = model_fit.learned_reference(reference, areas, fields[:4], valid[:4], 2, 10)
    assert basis.shape == (10, len(v), 3)
    assert np.abs(coding.gram(basis, M) - np.eye(10)).max() < 1e-8
    # The first 6 of 10 are the basis of 6 (up to sign): the held-out errors take one basis for every k.
    fewer = model_fit.learned_reference(reference, areas, fields[:4], valid[:4], 2, 6)
    assert np.abs(np.abs(np.einsum("inc,jnc,n->ij", fewer, basis[:6], areas)) - np.eye(6)).max() < 1e-8
    names = ["a", "a", "b", "b", "c"]
    held = model_fit.learned_reference_held_out(reference, areas, fields, valid, names,
                                                lambda e: np.ones(len(names), bool), [0, 1, 2], [10])
    # Each expression is a combination of the others': two components code it, none leave it all uncoded.
    assert held[2].max() < 1e-8
    assert held[0].min() > 1 - 1e-8
    assert 0.1 < np.median(held[1]) < 0.99


@pytest.mark.slow  # half a minute: the repair stage and the transfer of every field
@pytest.mark.skipif(not KIT.is_file(), reason="the ICT-FaceKit data (../shared/data) is absent")
def test_kit_fields_on_the_repaired_surface():
    from facemodes.surface import facekit
    from facemodes.io.mesh import border_loops

    kit = facekit.fe_fields(KIT, target_nodes=1500, takes=2, singles=False,
                            combinations={k: facekit.COMBINATIONS[k] for k in ("smile", "surprise")})
    assert abs(len(kit.vertices) / 1500 - 1) < 0.03 and len(border_loops(kit.faces)) == 1
    assert kit.in_filled_hole.sum() > 5  # eyes and mouth closed
    assert kit.takes == ["smile/take1", "smile/take2", "surprise/take1", "surprise/take2"]
    assert not kit.valid[:, kit.in_filled_hole].any() and np.all(kit.displacement[~kit.valid] == 0.0)
    assert kit.valid.mean() > 0.9
    # The kit's shapes are mostly along the skin (its README); a jaw drop moves the chin by centimetres.
    areas = model_fit.vertex_areas(kit.vertices, kit.faces)
    share = model_fit.normal_share(kit.vertices, kit.faces, kit.displacement, kit.valid, areas)
    assert np.all((share > 0.05) & (share < 0.6))
    assert np.linalg.norm(kit.displacement[2], axis=1).max() > 10.0


def _actor_on_disk(tmp_path):
    """A phantom actor's FE surface (face.ply) and its takes (d.h5) in `tmp_path`: (vertices, faces, fields)."""
    from facemodes.io.displacements import Displacements, write_displacements
    from facemodes.io.mesh import write_surface

    shape = face.actor_shape(2)
    v, f = face.face_mesh(400, shape)
    names, fields = _phantom_takes(v, shape)
    write_surface(tmp_path / "face.ply", v, f)
    takes = [f"{e}/take{i % 2 + 1}" for i, e in enumerate(names)]
    write_displacements(tmp_path / "d.h5", Displacements(fields, np.ones(fields.shape[:2], bool), takes))
    return v, f, fields


def test_fit_model_command_writes_a_fragment_and_a_figure(tmp_path, capsys):
    import yaml

    from facemodes import cli
    from facemodes.io.displacements import Displacements, write_displacements

    v, f, fields = _actor_on_disk(tmp_path)
    out, figure = tmp_path / "model.yaml", tmp_path / "fit.png"
    code = cli.main(["fit-model", str(tmp_path / "face.ply"), str(tmp_path / "d.h5"), "--out", str(out),
                     "--figure", str(figure), "--k", "5", "10", "--n-modes", "10", "--boundaries", "clamped,free",
                     "--max-evaluations", "4"])
    assert code == 0 and figure.stat().st_size > 1000
    fragment = yaml.safe_load(out.read_text())
    cfg = config.validate(fragment)
    assert cfg["modes"]["boundary"] in ("clamped", "free")
    lo, hi = model_fit.PARAMETERS["thickness_mm"]
    assert lo <= cfg["thickness"]["default_mm"] <= hi
    assert "leave-one-expression-out" in out.read_text() and "# basis: " in out.read_text()
    # One expression only: nothing to leave out, a one-line error.
    write_displacements(tmp_path / "one.h5", Displacements(fields[:2], np.ones((2, len(v)), bool),
                                                          ["smile/take1", "smile/take2"]))
    code = cli.main(["fit-model", str(tmp_path / "face.ply"), str(tmp_path / "one.h5"), "--out",
                     str(tmp_path / "x.yaml")])
    assert code == 2 and "at least two expressions" in capsys.readouterr().err
    assert not (tmp_path / "x.yaml").exists()


def test_fit_model_through_the_command_line_and_the_workflows_script_writes_the_same_model(tmp_path, capsys):
    """Both doors onto fit_model_file: `facemodes fit-model` with its options, the same command with those settings
    as config keys (fit.*, modes.n_modes), and the workflow's scripts/fit_model.py on that configuration write
    the same fitted model."""
    import yaml
    from doors import run_script

    from facemodes import cli

    _actor_on_disk(tmp_path)
    mesh, takes = str(tmp_path / "face.ply"), str(tmp_path / "d.h5")
    settings = {"fit": {"k": [5, 10, 40], "boundaries": ["clamped", "free"], "max_evaluations": 3,
                        "map_exponents": [], "softenings": [0.99]}, "modes": {"n_modes": 10}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(settings))
    assert cli.main(["fit-model", mesh, takes, "--out", str(tmp_path / "flags.yaml"), "--k", "5", "10", "40",
                     "--n-modes", "10", "--boundaries", "clamped,free", "--max-evaluations", "3", "--map-exponents",
                     "--softenings", "0.99"]) == 0
    assert cli.main(["fit-model", mesh, takes, "--out", str(tmp_path / "keys.yaml"), "--config",
                     str(tmp_path / "c.yaml")]) == 0
    run_script("fit_model", config=settings, log=tmp_path / "fit.log", wildcards={"actor": "ann"},
               input={"mesh": mesh, "displacements": takes},
               output={"model": tmp_path / "script.yaml", "figure": tmp_path / "fit.png"})
    fragments = [yaml.safe_load((tmp_path / name).read_text()) for name in ("flags.yaml", "keys.yaml", "script.yaml")]
    assert fragments[0] == fragments[1] == fragments[2]
    # The fragment and its figure are one set: a figure that cannot be written leaves no fragment.
    assert cli.main(["fit-model", mesh, takes, "--out", str(tmp_path / "lone.yaml"), "--config",
                     str(tmp_path / "c.yaml"), "--figure", str(tmp_path / "d.h5" / "fit.png")]) == 2
    assert "fit.png" in capsys.readouterr().err and not (tmp_path / "lone.yaml").exists()
    # k = 40 is above the 10 modes the model is for: left out, in both doors.
    assert "k=40" not in (tmp_path / "script.yaml").read_text() and "k=10" in (tmp_path / "script.yaml").read_text()
    assert (tmp_path / "fit.png").stat().st_size > 1000


def test_variation_modes_and_the_semantic_route_code_held_out_takes():
    # Takes that vary along two directions around their expression's mean: 2 means + 2 variation modes code a
    # held-out take of the same kind exactly; the means alone do not.
    rng = np.random.default_rng(3)
    v, f = face.face_mesh(300)
    n = len(v)
    base = rng.standard_normal((2, n, 3))
    var = rng.standard_normal((2, n, 3))
    names, fields = [], []
    for e in range(2):
        for _ in range(4):
            names.append(f"e{e}")
            fields.append(base[e] + np.tensordot(rng.standard_normal(2) * 0.2, var, axes=1))
    fields = np.array(fields)
    valid = np.ones(fields.shape[:2], bool)
    basis = fem.modal_basis(v, f, 20.0, n_modes=6)
    M = basis.mass_translational
    _, means = coding.expression_means(fields, valid, names, basis.shapes, M)
    modes = coding.variation_modes(fields, valid, names, means, M, 5)
    assert len(modes) == 2  # the deviations span two directions only
    assert np.abs(coding.gram(modes, M) - np.eye(2)).max() < 1e-8
    areas = model_fit.vertex_areas(v, f)
    with_variation = model_fit.semantic_held_out(basis.shapes, M, fields, valid, areas, names, [2, 4])
    assert np.all(with_variation[:, 1] < 1e-6) and np.all(with_variation[:, 0] > 1e-3)


def test_the_deck_writes_a_bending_factor_as_the_equivalent_section(tmp_path):
    from facemodes.fem import calculix

    v, f = structured_plate(50.0, 40.0, 4, 3)
    calculix.write_deck(tmp_path / "b.inp", v, f, 2.0, border_vertices(f), bending_factor=4.0)
    lines = (tmp_path / "b.inp").read_text().splitlines()
    after = {key: lines[lines.index(key) + 1] for key in ("*ELASTIC", "*DENSITY")}
    assert float(after["*ELASTIC"].split(",")[0]) == DEFAULT.E_mpa / 2
    assert float(after["*DENSITY"]) == DEFAULT.rho_t_per_mm3 / 2
    section = [i for i, line in enumerate(lines) if line.startswith("*SHELL SECTION")]
    assert [float(lines[i + 1]) for i in section] == [4.0]  # h sqrt(4)


def test_a_stiffness_factor_scales_the_frequencies_by_its_square_root():
    v, f = structured_plate(60.0, 40.0, 6, 4)
    a = fem.modal_basis(v, f, 2.0, n_modes=5)
    b = fem.modal_basis(v, f, 2.0, n_modes=5, stiffness_factor=np.full(len(f), 4.0))
    assert np.allclose(b.frequency_hz, 2 * a.frequency_hz, rtol=1e-8)


@pytest.mark.slow  # a minute or two: the repair stage on a real-face actor, twice
@pytest.mark.parametrize("nodes", [3000, 1500])
def test_fe_surface_of_a_real_face_actor_closes_its_openings(nodes):
    """The coding bench's real-face path: a phantom actor's neutral repaired as the raw kit is (eyes, mouth closed).
    At 3,000 nodes pymeshlab's hole closing made a 0 degree triangle beside the mouth, at 1,500 a hole of three
    points in a row (a T-junction) did."""
    from facemodes.capture import ict_face
    from facemodes.surface import facekit
    from facemodes.io.mesh import border_loops

    vertices, faces = ict_face.actor_mesh(0, 1)
    assert len(border_loops(faces)) > 1  # the kit's face area is open at the eyes and mouth
    fixed = facekit.fe_surface(vertices, faces, target_nodes=nodes, name="actor1")
    assert abs(len(fixed.vertices) / nodes - 1) < 0.03 and len(border_loops(fixed.faces)) == 1
    # The small holes left by the remeshing beside the mouth are closed with well-shaped triangles: no 0 degree
    # triangle (a 0 Hz mechanism), no edge of three triangles (pymeshlab's hole closing made both here).
    from facemodes.io.mesh import check_surface, min_angles_deg

    check_surface(fixed.vertices, fixed.faces, name="actor1", need_border=True)
    assert min_angles_deg(fixed.vertices, fixed.faces).min() > 5.0
    assert 5 < fixed.in_filled_hole.sum() < 0.2 * len(fixed.vertices)
    # Away from the fills the surface still is the actor's neutral: nearly every node within the transfer's
    # 0.5 mm of it (the border's smoothing and the fills' rims move a few further).
    from facemodes.capture.phantom import closest_points

    distance, _, _ = closest_points(fixed.vertices[~fixed.in_filled_hole], vertices, faces)
    assert np.median(np.abs(distance)) < 0.05 and np.mean(np.abs(distance) <= 0.5) > 0.95


def test_a_stiffness_region_is_applied_exactly_where_asked_and_recorded(tmp_path):
    v, f = face.face_mesh(800)
    region = {"stiffness_factor": 0.2, "radius_mm": 30.0, "transition_mm": 20.0, "below_nose_tip_mm": 30.0}
    cfg = config.validate({"material": {"regions": [region]}})
    s = shell_model.ShellModel.from_config(v, f, cfg).stiffness
    centre = v[np.argmax(v[:, 2])] - [0, 30.0, 0]
    r = np.linalg.norm(v[f].mean(axis=1) - centre, axis=1)
    assert np.all(s[r < 20] == 0.2) and np.all(s[r > 40] == 1.0)
    ramp = (r > 22) & (r < 38)
    assert ramp.any() and np.all((s[ramp] > 0.2) & (s[ramp] < 1.0))
    # The global stiffness changes on the DOFs of the region's triangles alone, by the factor on each.
    K1, M1 = shell_model.assemble(v, f, np.full(len(f), 5.0))
    Ks, Ms = shell_model.assemble(v, f, np.full(len(f), 5.0), stiffness_factor=s)
    touched = np.zeros(6 * len(v), bool)
    touched[(6 * f[s != 1.0][:, :, None] + np.arange(6)).ravel()] = True
    diff = abs(Ks - K1).tocoo()
    assert diff.nnz and np.all(touched[diff.row] & touched[diff.col])
    assert (Ms != M1).nnz == 0  # the mass stays
    one = np.flatnonzero(s == 0.2)[0]
    Ke = shell_element.element_stiffness(v[f[[one]]], 5.0, DEFAULT.E_mpa, DEFAULT.nu)[0]
    K_only, _ = shell_model.assemble(v, f[[one]], np.array([5.0]), stiffness_factor=np.array([0.2]))
    dofs = (6 * f[one][:, None] + np.arange(6)).ravel()
    assert np.allclose(K_only[dofs][:, dofs].toarray(), 0.2 * (Ke + Ke.T) / 2)
    # Recorded: the basis, the modes file (the field and its range, the regions), the CalculiX deck.
    basis = fem.build_modal_basis(v, f, cfg, n_modes=6, solver="scipy")
    assert np.array_equal(basis.stiffness_factor, s)
    write_modes(tmp_path / "m.h5", basis)
    back = read_modes(tmp_path / "m.h5")
    assert np.array_equal(back.stiffness_factor, s)
    assert back.provenance["stiffness_factor_min"] == 0.2 and back.provenance["stiffness_factor_max"] == 1.0
    assert '"stiffness_factor": 0.2' in back.provenance["stiffness_regions"]
    info = fem.write_calculix_deck(tmp_path / "m.inp", v, f, cfg, n_modes=5)
    lines = (tmp_path / "m.inp").read_text().splitlines()
    E = {}
    for i, line in enumerate(lines):
        if line.startswith("*MATERIAL, NAME="):
            E[line.split("=")[1]] = float(lines[i + 2].split(",")[0])
    assert E == info["material_E"] and np.isclose(min(E.values()), 0.2 * DEFAULT.E_mpa)
    # Every element's section carries the material of its own factor.
    elset, members = None, {}
    for line in lines:
        if line.startswith("*"):
            elset = line.split("=")[1] if line.startswith("*ELSET") else None
        elif elset:
            members.setdefault(elset, []).extend(int(x) for x in line.split(",") if x.strip())
    per_element = np.zeros(len(f))
    for name, ids in members.items():
        per_element[np.array(ids) - 1] = E[info["materials"][name]]
    assert np.allclose(per_element, DEFAULT.E_mpa * s, rtol=1e-11)


def test_fitted_stiffness_is_within_its_bounds_and_in_the_fragment():
    shape = face.actor_shape(1)
    v, f = face.face_mesh(400, shape)
    names, fields = _phantom_takes(v, shape)
    fit = model_fit.fit_model(v, f, fields, np.ones(fields.shape[:2], bool), names, config.load(), ks=(10,),
                              n_modes=10, boundaries=("clamped",), max_evaluations=5)
    lo, hi = model_fit.PARAMETERS["soft_stiffness"]
    assert lo <= fit.params["soft_stiffness"] <= hi
    cfg = config.validate(fit.fragment)
    s = shell_model.ShellModel.from_config(v, f, cfg).stiffness
    assert np.isclose(s.min(), fit.params["soft_stiffness"]) and s.max() == 1.0


def _bumps(v, centre, n, seed):
    """n displacement fields localised about `centre`: Gaussian bumps of 8-14 mm, random directions, mm."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        c, w = centre + rng.normal(0, 5, 3), rng.uniform(8, 14)
        out.append(np.exp(-((v - c) ** 2).sum(axis=1) / (2 * w * w))[:, None] * rng.normal(0, 1, 3))
    return np.array(out)


def test_a_stiffness_map_softens_where_the_takes_move_and_codes_new_ones_there_better():
    """Fields confined to the left cheek: the map made from six of them is soft there and leaves the rest stiffer,
    and the mapped model codes six others (not seen) with a smaller error at every k."""
    v, f = face.face_mesh(800, face.actor_shape(1))
    centre = v[np.argmin(np.linalg.norm(v - (v.mean(axis=0) + [25, -30, 0]), axis=1))]
    seen, unseen = _bumps(v, centre, 6, 0), _bumps(v, centre, 6, 1)
    valid = np.ones(seen.shape[:2], bool)
    cfg = config.load()
    basis = fem.build_modal_basis(v, f, cfg, n_modes=30, solver="scipy")
    factor = model_fit.stiffness_map(v, f, basis, seen, valid, k=10, exponent=0.5)
    assert np.isclose(np.exp(np.log(factor).mean()), 1.0) and factor.min() >= 1e-3 and factor.max() <= 1e3
    distance = np.linalg.norm(v[f].mean(axis=1) - centre, axis=1)
    assert np.median(factor[distance < 15]) < 0.2 * np.median(factor[distance > 50])
    mapped = fem.build_modal_basis(v, f, model_fit.with_stiffness_map(cfg, v, f, factor), n_modes=30, solver="scipy")
    areas = model_fit.vertex_areas(v, f)
    before = model_fit.errors_by_order(basis.shapes, basis.mass_translational, unseen, valid, areas, [5, 10, 20])[0]
    after = model_fit.errors_by_order(mapped.shapes, mapped.mass_translational, unseen, valid, areas, [5, 10, 20])[0]
    assert np.all(np.median(after, axis=0) < np.median(before, axis=0) - 0.1)
    # What the model file records is the map, to its steps (10^(1/16) apart).
    assert np.allclose(np.log10(mapped.stiffness_factor), np.log10(factor), atol=0.5 / shell_model.MAP_STEPS_PER_DECADE)
    assert mapped.provenance["stiffness_map"] is True and basis.provenance["stiffness_map"] is False


def test_a_stiffness_map_belongs_to_its_surface():
    from facemodes.config import ConfigError

    v, f = face.face_mesh(300)
    factor = np.exp(np.random.default_rng(0).normal(0, 1, len(f)))
    cfg = config.validate(model_fit.with_stiffness_map(config.load(), v, f, factor, exponent=0.5))
    assert np.allclose(shell_model.ShellModel.from_config(v, f, cfg).stiffness, shell_model.decode_stiffness_map(
        cfg["material"]["stiffness_map"], v, f))
    other_v, other_f = face.face_mesh(300, face.actor_shape(2))
    with pytest.raises(ConfigError, match="material.stiffness_map: made for another surface"):
        fem.build_modal_basis(other_v, other_f, cfg, n_modes=4, solver="scipy")
    cfg["material"]["stiffness_map"]["steps"] = cfg["material"]["stiffness_map"]["steps"][:-8]
    with pytest.raises(ConfigError, match=r"material.stiffness_map.steps: \d+ factors for 5\d\d triangles"):
        shell_model.ShellModel.from_config(v, f, cfg).stiffness


def test_the_fit_keeps_a_stiffness_map_only_when_held_out_expressions_gain(tmp_path):
    """Expressions that all move the same cheek: the map made without an expression codes it better, so the fit
    keeps the map, records its trial, and the fragment alone rebuilds the model it chose."""
    v, f = face.face_mesh(500, face.actor_shape(1))
    centre = v[np.argmin(np.linalg.norm(v - (v.mean(axis=0) + [25, -30, 0]), axis=1))]
    fields = _bumps(v, centre, 8, 2)
    names = [f"e{i // 2}" for i in range(8)]
    valid = np.ones(fields.shape[:2], bool)
    fit = model_fit.fit_model(v, f, fields, valid, names, config.load(), ks=(5, 10), n_modes=10,
                              boundaries=("clamped",), max_evaluations=3, map_exponents=(0.5,), map_groups=4,
                              softenings=(), generic=False)
    trial = fit.stiffness_map
    assert trial["exponent"] == 0.5 and trial["groups"] == 4
    assert all(trial["held_out"][k] < trial["without"][k] for k in (5, 10))
    entry = fit.fragment["material"]["stiffness_map"]
    rebuilt = fem.build_modal_basis(v, f, model_fit.apply_fragment(config.load(), fit.fragment), n_modes=5,
                                    solver="scipy")
    assert np.allclose(rebuilt.stiffness_factor, shell_model.ShellModel.from_config(v, f, fit.config).stiffness)
    assert rebuilt.provenance["stiffness_map"] and entry["exponent"] == 0.5
    model_fit.write_fragment(tmp_path / "m.yaml", fit)
    assert "# stiffness map: exponent 0.5" in (tmp_path / "m.yaml").read_text()
    # No exponent to try: no map.
    plain = model_fit.fit_model(v, f, fields, valid, names, config.load(), ks=(5, 10), n_modes=10,
                                boundaries=("clamped",), max_evaluations=2, map_exponents=(), softenings=())
    assert plain.fragment["material"]["stiffness_map"] is None and plain.stiffness_map == {}


def _softening_case():
    """A curved clamped plate, its natural modes, the DOFs its border holds and five independent fields, zero on
    the border, mostly in-plane (which a plate's first modes code badly)."""
    v, f = structured_plate(100.0, 60.0, 14, 9)
    v[:, 2] = 3e-3 * (v[:, 0] - 50) ** 2
    # A plate has no face frame of its own: the mouth region's placement is given, as it was in the plate's frame.
    cfg = config.validate({"thickness": {"default_mm": 2.0, "upper_mm": None, "up": [0.0, 1.0, 0.0],
                                         "front": [0.0, 0.0, 1.0]}, "modes": {"boundary": "clamped"}})
    natural = fem.build_modal_basis(v, f, cfg, n_modes=60, solver="scipy")
    model = shell_model.ShellModel.from_config(v, f, cfg)
    K, M = model.assemble()
    x, y = (v[:, 0] - 50) / 50, (v[:, 1] - 30) / 30
    bubble = (1 - x**2) * (1 - y**2)
    fields = np.stack([bubble[:, None] * np.stack([np.sin(a * x), np.cos(b * y) * x, 0.2 * x * y**a], axis=1)
                       for a, b in [(1, 2), (2, 1), (3, 3), (4, 2), (2, 4)]])
    return v, f, natural, K, M, fields, model.held_dofs()


def test_no_softening_gives_the_natural_modes_back():
    v, f, natural, K, M, fields, held = _softening_case()
    (same,) = fem.soften(natural, K, M, fields, [0.0], 20, held)
    assert np.allclose(same.frequency_hz, natural.frequency_hz[:20], rtol=1e-6)
    # The same modes, up to sign: each one's mass product with its natural twin is +-1.
    Mt = natural.mass_translational
    overlap = np.einsum("ki,ki->k", same.shapes.reshape(20, -1), (Mt @ natural.shapes[:20].reshape(20, -1).T).T)
    assert np.allclose(np.abs(overlap), 1.0, atol=1e-5)
    assert same.provenance["softening"] == 0.0 and same.provenance["softened_deformations"] == 5


def test_softened_modes_are_mass_orthonormal_and_code_the_deformations_they_were_softened_along():
    v, f, natural, K, M, fields, held = _softening_case()
    areas = model_fit.vertex_areas(v, f)
    valid = np.ones(fields.shape[:2], bool)
    plain, soft, limp = fem.soften(natural, K, M, fields, [0.0, 0.99, 1.0], 20, held)
    for b in (soft, limp):
        Q = np.concatenate([b.shapes, b.rotations], axis=2).reshape(20, -1)
        assert np.abs(Q @ M @ Q.T - np.eye(20)).max() < 1e-8
        assert np.all(np.diff(b.frequency_hz) >= -1e-9)
    # s = 1: the deformations' span costs nothing, five mechanisms at 0 Hz that code each of them exactly.
    assert np.all(limp.frequency_hz[:5] < 1e-6 * limp.frequency_hz[5])
    exact = model_fit.errors_by_order(limp.shapes, limp.mass_translational, fields, valid, areas, [5])[0]
    assert exact.max() < 1e-8
    # Softer along them, the first modes code them better than the natural modes do; the frequencies only fall.
    before = model_fit.errors_by_order(plain.shapes, plain.mass_translational, fields, valid, areas, [10])[0]
    after = model_fit.errors_by_order(soft.shapes, soft.mass_translational, fields, valid, areas, [10])[0]
    assert np.all(after < 0.5 * before)
    assert np.all(soft.frequency_hz <= plain.frequency_hz * (1 + 1e-9))


def test_a_normalized_softening_counts_every_take_alike_however_far_it_moves():
    """Normalized (the default): each take is scaled to unit mass norm before the variance weighting, so one take
    three times as large, or one a tenth as large, gives the same model; the variance weighting's changes; and a
    take that does not move is left out, not divided by zero."""
    v, f, natural, K, M, fields, held = _softening_case()
    louder = fields.copy()
    louder[0] *= 3.0
    louder[1] *= 0.1
    (normalized,) = fem.soften(natural, K, M, fields, [0.9], 20, held)
    assert normalized.provenance["softening_weighting"] == "normalized"
    (normalized_louder,) = fem.soften(natural, K, M, louder, [0.9], 20, held)
    assert np.allclose(normalized.frequency_hz, normalized_louder.frequency_hz, rtol=1e-8)
    (weighted,) = fem.soften(natural, K, M, fields, [0.9], 20, held, "variance")
    (weighted_louder,) = fem.soften(natural, K, M, louder, [0.9], 20, held, "variance")
    assert not np.allclose(weighted.frequency_hz, weighted_louder.frequency_hz, rtol=1e-3)
    (with_still,) = fem.soften(natural, K, M, np.concatenate([fields, np.zeros_like(fields[:1])]), [0.9], 20, held)
    assert np.isfinite(with_still.frequency_hz).all()
    assert np.allclose(with_still.frequency_hz, normalized.frequency_hz, rtol=1e-8)
    assert with_still.provenance["softened_deformations"] == normalized.provenance["softened_deformations"]


def test_a_variance_weighted_softening_softens_most_what_the_takes_move_most():
    """Uniform: the softened model depends on the takes' span alone, so one take three times as large changes
    nothing. Variance: that take's direction carries more of their energy and is softened more, so
    the first modes code it better than when it was as large as the others; s = 0 and 1 are the uniform ones'."""
    v, f, natural, K, M, fields, held = _softening_case()
    areas = model_fit.vertex_areas(v, f)
    valid = np.ones(fields.shape[:2], bool)
    louder = fields.copy()
    louder[0] *= 3.0
    first = lambda b: model_fit.errors_by_order(b.shapes, b.mass_translational, fields[:1], valid[:1], areas, [2])[0]
    (even,) = fem.soften(natural, K, M, fields, [0.9], 20, held, "uniform")
    (even_louder,) = fem.soften(natural, K, M, louder, [0.9], 20, held, "uniform")
    assert np.allclose(even.frequency_hz, even_louder.frequency_hz, rtol=1e-8)
    (weighted,) = fem.soften(natural, K, M, fields, [0.9], 20, held, "variance")
    (weighted_louder,) = fem.soften(natural, K, M, louder, [0.9], 20, held, "variance")
    assert weighted.provenance["softening_weighting"] == "variance"
    assert first(weighted_louder) < 0.5 * first(weighted), (first(weighted_louder), first(weighted))
    for s in (0.0, 1.0):
        a, b = fem.soften(natural, K, M, louder, [s], 20, held, "uniform")[0], fem.soften(natural, K, M, louder,
                                                                                            [s], 20, held,
                                                                                            "variance")[0]
        assert np.allclose(a.frequency_hz, b.frequency_hz, rtol=1e-8, atol=1e-9 * natural.frequency_hz[0])
    with pytest.raises(ValueError, match="softening weighting must be one of normalized, variance, uniform, not"):
        fem.soften(natural, K, M, fields, [0.5], 10, held, "even")


def test_softening_outside_zero_to_one_too_many_modes_and_modes_without_rotations_are_refused():
    v, f, natural, K, M, fields, held = _softening_case()
    with pytest.raises(ValueError, match=r"softening must be within \[0, 1\], not 1.5"):
        fem.soften(natural, K, M, fields, [1.5], 10)
    with pytest.raises(ValueError, match=r"70 softened modes asked of a space of 65 \(60 natural modes and 5 "):
        fem.soften(natural, K, M, fields, [0.5], 70, held)
    natural.rotations = None
    with pytest.raises(ValueError, match="rotations"):
        fem.soften(natural, K, M, fields, [0.5], 10)


def test_an_expression_held_out_leaves_out_every_kit_shape_it_is_made_of():
    from facemodes.surface import facekit

    names = ["smile", "smile", "mouthSmile_L", "cheekSquint_R", "jawOpen", "surprise", "eyeBlink_L"]
    assert facekit.unseen_by(names, "smile").tolist() == [False, False, False, False, True, True, True]
    assert facekit.unseen_by(names, "jawOpen").tolist() == [True, True, True, True, False, False, True]
    assert facekit.unseen_by(names, "eyeBlink_L").tolist() == [True] * 6 + [False]
    # Both sides: mouthSmile_L, mouthSmile_R's other side, is left out too (and smile, which holds both).
    assert facekit.unseen_by(names, "mouthSmile_R", both_sides=True).tolist() == [False, False, False, True, True,
                                                                                   True, True]
    assert facekit.unseen_by(names, "mouthSmile_R").tolist() == [False, False, True, True, True, True, True]
    assert facekit.unseen_by(names, "eyeBlink_R", both_sides=True).tolist() == [True] * 6 + [False]


@pytest.mark.slow
@pytest.mark.skipif(not KIT.is_file(), reason="ICT-FaceKit data absent (../shared/data)")
def test_the_softened_default_codes_unseen_real_expressions_in_few_numbers():
    """The coding issue's targets on real expression shapes: each of the kit's 61 expressions coded by the package
    default softened (s = 0.995, normalized) along the fields that share none of its shapes and their mirror images:
    over the 77 fields, median error (area norm) at most 25 % at 50 numbers and 12 % at 200, and below the
    Laplace-Beltrami reference from 20 to 200 numbers, over the 77 fields and over the combinations alone."""
    from facemodes.surface import facekit

    kit = facekit.fe_fields(KIT, target_nodes=3000, takes=3)
    v, f, d, valid, expr = kit.vertices, kit.faces, kit.displacement, kit.valid, kit.expressions
    cfg = config.load()
    natural = fem.build_modal_basis(v, f, cfg, n_modes=600, solver="scipy")
    model = shell_model.ShellModel.from_config(v, f, cfg)
    K, M = model.assemble()
    ks = [20, 50, 100, 200]
    held = model_fit.softened_held_out(natural, K, M, d, valid, expr, lambda e: facekit.unseen_by(expr, e), [0.995],
                                       ks, held=model.held_dofs(), mirror=model.mirror_plane())[0.995]
    areas = model_fit.vertex_areas(v, f)
    lb, lb_m = model_fit.laplace_beltrami_basis(v, f, max(ks), "dirichlet")
    reference = model_fit.errors_by_order(lb, lb_m, d, valid, areas, ks)[0]
    median = np.median(held, axis=0)
    assert median[1] <= 0.25 and median[3] <= 0.12, median
    assert np.all(median < np.median(reference, axis=0)), (median, np.median(reference, axis=0))
    combo = np.array([e in facekit.COMBINATIONS for e in expr])
    assert np.all(np.median(held[combo], axis=0) < np.median(reference[combo], axis=0))


def test_the_softening_trial_measures_the_model_the_modes_command_builds():
    """What the trial codes an expression with is the basis `modes` would build softened along the other
    expressions' takes: the border holds the same DOFs in both (a clamped border's rotations stay 0)."""
    shape = face.actor_shape(1)
    v, f = face.face_mesh(400, shape)
    names, fields = _phantom_takes(v, shape)
    valid = np.ones(fields.shape[:2], bool)
    cfg = config.load()
    cfg["modes"].update(softening=0.99, softening_subspace_modes=60)
    plain = {**cfg, "modes": {**cfg["modes"], "softening": 0.0}}
    natural = fem.build_modal_basis(v, f, plain, n_modes=60, solver="scipy")
    model = shell_model.ShellModel.from_config(v, f, plain)
    K, M = model.assemble()
    ks = [5, 20]
    held = model_fit.softened_held_out(natural, K, M, fields, valid, names, lambda e: np.ones(len(names), bool),
                                       [0.99], ks, held=model.held_dofs())[0.99]
    areas = model_fit.vertex_areas(v, f)
    labels = np.array(names)
    for e in sorted(set(names)):
        built = fem.build_modal_basis(v, f, cfg, n_modes=20, solver="scipy", deformations=fields[labels != e])
        assert np.all(built.rotations[:, built.border] == 0.0)  # clamped
        errors = model_fit.errors_by_order(built.shapes, built.mass_translational, fields[labels == e],
                                           valid[labels == e], areas, ks)[0]
        assert np.allclose(errors, held[labels == e], atol=1e-8), (e, errors, held[labels == e])


def test_the_softening_trial_learns_only_from_what_unseen_allows():
    """fit_softening's `unseen`: by default each expression is coded by the model softened along every other
    expression's takes; allowed only one other expression, the same trial codes the held-out expressions worse."""
    shape = face.actor_shape(1)
    v, f = face.face_mesh(500, shape)
    names, fields = _phantom_takes(v, shape)
    valid = np.ones(fields.shape[:2], bool)
    cfg = config.load()
    _, every = model_fit.fit_softening(v, f, fields, valid, names, cfg, (10, 30), 30, [0.995], generic=False)
    _, same = model_fit.fit_softening(v, f, fields, valid, names, cfg, (10, 30), 30, [0.995],
                                      unseen=lambda e: np.array(names) != e, generic=False)
    assert same == every and every["softening"] == 0.995
    order = sorted(set(names))
    one_other = lambda e: np.array(names) == order[(order.index(e) + 1) % len(order)]
    _, fewer = model_fit.fit_softening(v, f, fields, valid, names, cfg, (10, 30), 30, [0.995], unseen=one_other,
                                       generic=False)
    # Softened along less, or not at all (then its figures are the plain shell's): worse either way.
    assert fewer["held_out"][10] > every["held_out"][10], (fewer, every)


def test_the_modes_command_softens_along_takes_and_records_it(tmp_path, capsys):
    from facemodes import cli

    v, f, fields = _actor_on_disk(tmp_path)
    valid = np.ones(fields.shape[:2], bool)
    plain, soft = tmp_path / "plain.h5", tmp_path / "soft.h5"
    assert cli.main(["modes", str(tmp_path / "face.ply"), "--out", str(plain), "--n-modes", "10"]) == 0
    assert cli.main(["modes", str(tmp_path / "face.ply"), "--out", str(soft), "--n-modes", "10", "--softening",
                     "0.99", "--displacements", str(tmp_path / "d.h5")]) == 0
    a, b = read_modes(plain), read_modes(soft)
    assert b.provenance["softening"] == 0.99 and a.provenance["softening"] == 0.0
    assert b.provenance["softening_weighting"] == "normalized"
    assert b.provenance["softened_deformations"] == np.linalg.matrix_rank(fields.reshape(len(fields), -1))
    # The takes it was softened along are coded better by its ten modes than by the plain shell's.
    areas = model_fit.vertex_areas(v, f)
    before = model_fit.errors_by_order(a.shapes, a.mass_translational, fields, valid, areas, [10])[0]
    after = model_fit.errors_by_order(b.shapes, b.mass_translational, fields, valid, areas, [10])[0]
    assert np.median(after) < 0.5 * np.median(before)
    # Softening without takes, takes without softening, or with ccx: a one-line error, no file.
    for extra, words in ((["--softening", "0.5"], "none were given"),
                         (["--displacements", str(tmp_path / "d.h5")], "learns nothing from them"),
                         (["--softening", "0.5", "--solver", "calculix", "--displacements", str(tmp_path / "d.h5")],
                          "needs the scipy solver")):
        capsys.readouterr()
        assert cli.main(["modes", str(tmp_path / "face.ply"), "--out", str(tmp_path / "x.h5"), *extra]) == 2
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "x.h5").exists()
    with pytest.raises(config.ConfigError, match="key modes.softening"):
        config.validate({"modes": {"softening": 1.5}})
    # The uniform weighting, asked on the command line, is the one the file records.
    even = tmp_path / "even.h5"
    assert cli.main(["modes", str(tmp_path / "face.ply"), "--out", str(even), "--n-modes", "10", "--softening",
                     "0.99", "--softening-weighting", "uniform", "--displacements", str(tmp_path / "d.h5")]) == 0
    assert read_modes(even).provenance["softening_weighting"] == "uniform"
    assert not np.allclose(read_modes(even).frequency_hz, b.frequency_hz)


def test_the_fit_softens_the_model_only_when_held_out_expressions_gain(tmp_path):
    """The phantom's expressions share the face's motion: softened along the other expressions' takes, the model
    codes each held-out expression better than the unsoftened one, so a fit that weighs softenings alone keeps
    one, says so in the fragment, and a modes file built from the fragment records it. With the generic basis
    among the candidates (the default), the choice is the candidate the trial measured best among those at or
    below the generic basis at every k, and the fragment rebuilds that basis."""
    shape = face.actor_shape(1)
    v, f = face.face_mesh(500, shape)
    names, fields = _phantom_takes(v, shape)
    valid = np.ones(fields.shape[:2], bool)
    fit = model_fit.fit_model(v, f, fields, valid, names, config.load(), ks=(10, 30), n_modes=30,
                              boundaries=("clamped",), max_evaluations=3, map_exponents=(), generic=False)
    trial = fit.softening
    assert trial["softening"] in model_fit.SOFTENINGS
    assert all(trial["held_out"][k] < trial["without"][k] for k in (10, 30))
    assert fit.fragment["modes"]["softening"] == trial["softening"] == fit.config["modes"]["softening"]
    # Tried along the takes' mirror images too (the face has a mirror plane); the choice is the fragment's.
    assert fit.fragment["modes"]["softening_mirrored"] == trial["mirrored"] == fit.config["modes"]["softening_mirrored"]
    model_fit.write_fragment(tmp_path / "m.yaml", fit)
    text = (tmp_path / "m.yaml").read_text()
    assert f"# basis: {trial['chosen']} (" in text and trial["chosen"].startswith(f"shell softened {trial['softening']:g}")
    assert (", mirrored (" in text) == trial["mirrored"]
    basis = fem.build_modal_basis(v, f, config.validate(read_fragment(tmp_path / "m.yaml")), n_modes=10,
                                  solver="scipy", deformations=fields)
    assert basis.provenance["softening_mirrored"] == trial["mirrored"]
    # The generic basis among the candidates: the least mean error among those never above it.
    cfg, trial = model_fit.fit_softening(v, f, fields, valid, names, fit.config, (10, 30), 30)
    ref = trial["reference"]
    eligible = {label: m for label, m in trial["candidates"].items() if all(m[k] <= ref[k] for k in (10, 30))
                and (label == "generic" or min(trial["wins"][label].values()) >= trial["wins_needed"])}
    assert trial["chosen"] == min(eligible, key=lambda label: sum(eligible[label].values()))
    assert trial["held_out"][30] < ref[30]  # these expressions share motion: a basis from the takes wins
    assert "expected at" in trial["regime"]
    fragment = dict(fit.fragment, modes={**fit.fragment["modes"], "basis": cfg["modes"]["basis"],
                                         "learned_directions": cfg["modes"]["learned_directions"],
                                         "softening": cfg["modes"]["softening"]})
    rebuilt = fem.build_modal_basis(v, f, config.validate(fragment), n_modes=30, solver="scipy",
                                    deformations=fields)
    assert rebuilt.provenance["basis"] == trial["basis"]
    # Nothing to try: the plain shell, and the fragment says 0.
    plain = model_fit.fit_model(v, f, fields, valid, names, config.load(), ks=(10, 30), n_modes=30,
                                boundaries=("clamped",), max_evaluations=2, map_exponents=(), softenings=(),
                                generic=False)
    assert plain.softening == {} and plain.fragment["modes"]["softening"] == 0.0
