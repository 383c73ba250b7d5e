"""The FE surface repaired from the measured neutral, and takes transferred onto it, against the phantom's truth
(640 x 512, 3000 nodes: the issue's figures at 1280 x 1024 and 5,000-10,000 nodes come from bench/repair.py)."""

import numpy as np
import pytest

from facemodes.capture import face, phantom
from facemodes.report import accuracy
from facemodes.io import mesh
from facemodes.measure import reconstruct
from facemodes.surface import repair
from facemodes.io.neutral import neutral_mesh
from facemodes.io.truth import truth_rig


@pytest.fixture(scope="module")
def repaired(measured):
    vertices, faces = neutral_mesh(measured.rec)
    return vertices, faces, repair.repair(vertices, faces, target_nodes=3000)


def test_the_fe_surface_is_one_clean_manifold_of_the_target_size(repaired):
    _, _, r = repaired
    assert abs(len(r.vertices) / 3000 - 1) < 0.05
    mesh.check_surface(r.vertices, r.faces, need_border=True)  # one component, manifold, no degenerate faces
    assert len(mesh.border_loops(r.faces)) == 1
    assert mesh.min_angles_deg(r.vertices, r.faces).min() >= 20.0
    rep = r.report
    assert rep.nodes == len(r.vertices) and rep.border_loops == 1 and rep.min_angle_deg >= 20
    # The eyes and brows are untextured: they are the largest fills, each hundreds of mm^2.
    assert len(rep.holes_filled) >= 2 and rep.holes_filled[1] > 200
    assert 0 < r.in_filled_hole.sum() == rep.filled_nodes < 0.2 * len(r.vertices)


def test_the_fe_surface_follows_the_true_face(measured, repaired):
    _, _, r = repaired
    d, pf = accuracy.distance_to_surface(r.vertices, measured.face_R, measured.face_t, face.actor_shape(1))
    skin = face.regions(pf[:, 0], pf[:, 1], face.actor_shape(1)) == face.REGIONS["skin"]
    measured_rms = np.sqrt(np.mean(d[~r.in_filled_hole] ** 2))
    skin_rms = np.sqrt(np.mean(d[~r.in_filled_hole & skin] ** 2))
    fill_rms = np.sqrt(np.mean(d[r.in_filled_hole] ** 2))
    # Reached here: about 0.10 mm over measured nodes (0.07 on skin; lips and brows are coarse at 3.3 mm edges)
    # and 0.6 mm inside fills; the issue's 0.05 / 0.5 mm are for 5,000-10,000 nodes at 1280 x 1024.
    assert skin_rms < 0.1 and measured_rms < 0.15 and fill_rms < 0.8, (skin_rms, measured_rms, fill_rms)
    # Fills follow the face (a thin-plate fill), not a flat membrane across the eye sockets: a few tenths of a mm.
    assert np.median(np.abs(d[r.in_filled_hole])) < 0.5


def test_biharmonic_fairing_follows_the_curvature_around_a_hole():
    # A hole in a paraboloid 0.48 mm deep at its rim: a membrane (Laplacian) fill sags 0.28 mm off the surface,
    # the thin-plate fill stays within 0.035 mm of it (the umbrella operator is not exact on this grid).
    v, f = mesh.structured_plate(20.0, 20.0, 20, 20)
    surface = lambda x, y: 0.02 * (x - 10) ** 2 + 0.01 * (y - 10) ** 2
    v[:, 2] = surface(v[:, 0], v[:, 1])
    free = (np.abs(v[:, 0] - 10) < 4) & (np.abs(v[:, 1] - 10) < 4)
    start = v.copy()
    start[free, 2] = 5.0
    out = repair.fair(start, f, free)
    assert np.abs(out[free, 2] - surface(out[free, 0], out[free, 1])).max() < 0.035
    assert np.array_equal(out[~free], start[~free])


def test_transfer_recovers_the_true_displacement_at_valid_nodes(measured, repaired):
    from facemodes.capture import expressions

    vertices, faces, r = repaired
    rows = measured.rec.valid
    d, ok = repair.transfer(vertices, faces, measured.take.displacement[rows], measured.take.valid[rows], r.vertices,
                            r.in_filled_hole)
    assert not ok[r.in_filled_hole].any()  # no measurement is invented in a filled hole
    assert ok.mean() > 0.75
    pf = (r.vertices - measured.face_t) @ measured.face_R
    truth = expressions.displacement(pf, "smile", face.actor_shape(1), actor_seed=1, take=0) @ measured.face_R.T
    error = np.linalg.norm(d[ok] - truth[ok], axis=1)
    assert np.sqrt(np.mean(error**2)) < 0.06, np.sqrt(np.mean(error**2))
    assert np.all(d[~ok] == 0)


def test_transfer_masks_nodes_near_unmeasured_vertices():
    v, f = mesh.structured_plate(10.0, 10.0, 10, 10)
    displacement = np.tile([0.0, 0.0, 1.0], (len(v), 1))
    valid = ~((v[:, 0] > 4.5) & (v[:, 0] < 5.5))  # one column of vertices not tracked
    nodes = np.column_stack([np.linspace(0.2, 9.8, 49), np.full(49, 5.3), np.zeros(49)])
    d, ok = repair.transfer(v, f, displacement, valid, nodes, np.zeros(49, bool))
    near = (nodes[:, 0] > 4.0) & (nodes[:, 0] < 6.0)
    assert not ok[near].any() and ok[~near].all()
    assert np.allclose(d[ok, 2], 1.0)
    # Too far from the measured surface: not measured either.
    _, ok_far = repair.transfer(v, f, displacement, np.ones(len(v), bool), nodes + [0, 0, 1.0], np.zeros(49, bool))
    assert not ok_far.any()


def test_bad_input_is_refused_with_its_name(tmp_path):
    v, f = mesh.structured_plate(10.0, 10.0, 10, 10)
    with pytest.raises(repair.RepairError, match="scan.ply: the mesh is empty"):
        repair.repair(np.zeros((0, 3)), np.zeros((0, 3), int), name="scan.ply")
    with pytest.raises(repair.RepairError, match="scan.ply: target node count 50 is out of range"):
        repair.repair(v, f, target_nodes=50, name="scan.ply")
    # A closed surface (a tetrahedron) has no border to clamp.
    tv = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    tf = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    with pytest.raises(repair.RepairError, match="closed.ply: the mesh has no border"):
        repair.repair(tv, tf, name="closed.ply")
    with pytest.raises(repair.RepairError, match="missing.ply: no such file"):
        repair.repair_file(tmp_path / "missing.ply", tmp_path / "out.ply")
    assert not (tmp_path / "out.ply").exists()


def test_closest_points_is_exact_on_a_plate():
    v, f = mesh.structured_plate(10.0, 10.0, 5, 5)
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-2, 12, 500), rng.uniform(-2, 12, 500), rng.normal(0, 1, 500)])
    _, w, d = mesh.closest_points(v, f, p)
    q = np.clip(p[:, :2], 0, 10)
    assert np.allclose(d, np.hypot(np.linalg.norm(p[:, :2] - q, axis=1), p[:, 2]), atol=1e-12)
    assert (w >= -1e-12).all() and np.allclose(w.sum(axis=1), 1)


def test_crop_keeps_the_surface_within_the_radius_and_fills_a_hole():
    v, f = mesh.structured_plate(60.0, 60.0, 60, 60)
    v[:, 2] = 0.01 * (v[:, 0] - 30) ** 2  # a gentle cylinder
    hole = np.hypot(v[:, 0] - 35, v[:, 1] - 30) < 4  # a hole off the centre, away from the crop
    keep = ~hole[f].any(axis=1)
    used = np.unique(f[keep])
    index = np.full(len(v), -1)
    index[used] = np.arange(len(used))
    r = repair.repair(v[used], index[f[keep]], target_nodes=600, crop_radius_mm=20.0)
    centre = v[used].mean(axis=0)
    assert np.linalg.norm(r.vertices - centre, axis=1).max() < 20.5
    assert len(mesh.border_loops(r.faces)) == 1 and len(r.report.holes_filled) == 1
    assert abs(r.report.holes_filled[0] - np.pi * 16) < 0.35 * np.pi * 16  # the hole's area, ~50 mm^2
    filled = r.vertices[r.in_filled_hole]
    assert len(filled) > 0 and (np.hypot(filled[:, 0] - 35, filled[:, 1] - 30) < 6).all()
    # The fill follows the cylinder (a thin plate), within a few hundredths of a millimetre.
    assert np.abs(filled[:, 2] - 0.01 * (filled[:, 0] - 30) ** 2).max() < 0.05


@pytest.mark.slow
def test_the_repair_issue_targets_at_1280x1024(tmp_path):
    """The repair issue's figures at its resolution (1280 x 1024, 1 grey level, the true rig) and 6,000 nodes."""
    import cv2
    import h5py

    from facemodes.capture import expressions
    from facemodes.measure import track

    phantom.write_dataset(tmp_path, seed=0, actors=1, takes=1, image_size=(1280, 1024), n_boards=3,
                          chessboard=False, expression_names=("smile",), face_model="procedural")
    read = lambda p: cv2.imread(str(tmp_path / "actors" / "actor1" / p), cv2.IMREAD_GRAYSCALE)
    rig = truth_rig(tmp_path / "truth.h5")
    with h5py.File(tmp_path / "truth.h5") as f:
        R, t = f["rig/face_R"][()], f["rig/face_t"][()]
    nl = read("neutral/left.png")
    rec = reconstruct.reconstruct(rig, nl, read("neutral/right.png"), step=4, radius=8)
    vertices, faces = neutral_mesh(rec)
    take = track.track(rig, rec, nl, read("smile/take1/left.png"), read("smile/take1/right.png"), radius=8)
    r = repair.repair(vertices, faces, target_nodes=6000)
    shape = face.actor_shape(1)
    d, _ = accuracy.distance_to_surface(r.vertices, R, t, shape)
    fill = r.in_filled_hole
    assert abs(len(r.vertices) / 6000 - 1) < 0.05 and mesh.min_angles_deg(r.vertices, r.faces).min() >= 20
    assert np.sqrt(np.mean(d[~fill] ** 2)) <= 0.05  # measured here: 0.029 mm
    assert np.sqrt(np.mean(d[fill] ** 2)) <= 0.5  # 0.16 mm (the largest node: 0.57 mm, in a fold)
    disp, ok = repair.transfer(vertices, faces, take.displacement[rec.valid], take.valid[rec.valid], r.vertices, fill)
    truth = expressions.displacement((r.vertices - t) @ R, "smile", shape, actor_seed=1, take=0) @ R.T
    error = np.linalg.norm(disp[ok] - truth[ok], axis=1)
    assert ok.mean() > 0.8 and np.sqrt(np.mean(error**2)) <= 0.03  # 0.022 mm


def test_check_surface_refuses_a_degenerate_triangle_and_the_flip_removes_it():
    # A triangle whose third corner lies almost on its longest edge: an angle near 0 degree, an area that is not
    # zero, a 0 Hz mechanism of the shell. The check names it; the repair stage's flip replaces it.
    v = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, -1e-5, 0.0], [1.0, 1.0, 0.0], [1.0, -1.0, 0.0]])
    f = np.array([[0, 1, 3], [1, 0, 2], [0, 4, 2], [2, 4, 1]])
    assert mesh.min_angles_deg(v, f).min() < 1e-3
    with pytest.raises(mesh.MeshError, match=r"angle under 1 degree \(first: face 1,"):
        mesh.check_surface(v, f, name="sliver")
    fixed = repair._flip_bad_triangles(v, f, 20.0)
    mesh.check_surface(v, fixed, name="flipped", need_border=True)
    assert mesh.min_angles_deg(v, fixed).min() > 20.0
    assert np.isclose(mesh.face_areas(v, fixed).sum(), mesh.face_areas(v, f).sum())
    # A 0-area sliver (three corners in a row) has no normal of its own: the flip still replaces it.
    v[2, 1] = 0.0
    fixed = repair._flip_bad_triangles(v, f, 20.0)
    assert mesh.min_angles_deg(v, fixed).min() > 20.0


def test_every_hole_but_the_outer_border_is_closed_however_large():
    # A 100 mm square with a hole whose border is 0.55 of the outer one's: closed (the design: one border loop).
    v, f = mesh.structured_plate(100.0, 100.0, 50, 50)
    v[:, 2] = 2e-3 * ((v[:, 0] - 50) ** 2 + (v[:, 1] - 50) ** 2)  # a gentle dome, so the fill has a shape to follow
    centroids = v[f].mean(axis=1)
    holed = f[np.hypot(centroids[:, 0] - 50, centroids[:, 1] - 50) > 35.0]
    loops = mesh.border_loops(holed)
    assert len(loops) == 2 and len(loops[1]) > 0.5 * len(loops[0])
    r = repair.repair(v, holed, target_nodes=1500)
    assert r.report.border_loops == 1 and len(mesh.border_loops(r.faces)) == 1
    assert r.in_filled_hole.any() and len(r.report.holes_filled) == 1
    # The fill follows the dome (biharmonic fairing), not a flat lid.
    filled = r.vertices[r.in_filled_hole]
    dome = 2e-3 * ((filled[:, 0] - 50) ** 2 + (filled[:, 1] - 50) ** 2)
    assert np.abs(filled[:, 2] - dome).max() < 1.0


@pytest.mark.slow
def test_a_measured_neutral_with_a_large_hole_gets_one_border_loop(tmp_path):
    # Seed 1's first actor, measured at 640 x 512: a hole about an eye half as long as the outer border, which the
    # earlier rule (holes under half the outer border) left open.
    phantom.write_dataset(tmp_path, seed=1, actors=1, takes=1, image_size=(640, 512), n_boards=3, chessboard=False,
                          expression_names=("smile",))
    import cv2

    read = lambda p: cv2.imread(str(tmp_path / "actors" / "actor1" / "neutral" / p), cv2.IMREAD_GRAYSCALE)
    rec = reconstruct.reconstruct(truth_rig(tmp_path / "truth.h5"), read("left.png"), read("right.png"),
                                  step=4, radius=8)
    vertices, faces = neutral_mesh(rec)
    loops = mesh.border_loops(faces)
    assert len(loops[1]) >= 0.45 * len(loops[0])  # the large hole is there
    r = repair.repair(vertices, faces, target_nodes=3000)
    assert r.report.border_loops == 1 and len(mesh.border_loops(r.faces)) == 1
    assert abs(len(r.vertices) / 3000 - 1) < 0.05
