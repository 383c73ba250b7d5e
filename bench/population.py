"""The population route on a measured phantom session: registration against the truth, leave one actor out
(recognition, coding in the population basis against the actor's own), expression transfer, and a new actor's
cost.

    python bench/population.py --results RESULTS --truth SESSION/truth.h5 [--softening 0.9] [--n-modes 200]
    python bench/population.py --scale [--nodes 3000] [--takes 1000 2000 4000] [--directions 500]

RESULTS is the results/ folder of a workflow run on the session (each actor's face.ply and displacements.h5: the
real chain, rig calibrated from the session's boards). The figures in docs/population.md come from:

    facemodes phantom --out SESSION --config bench/population.yaml
    snakemake -s Snakefile --directory RUN --configfile bench/population.yaml --config dataset=SESSION -j2 \\
        $(for a in 1 2 3 4 5 6; do echo results/actor$a/displacements.h5; done)
    python bench/population.py --results RUN/results --truth SESSION/truth.h5

1. Registration: the default template (--nodes, the face model's generic neutral) onto each actor's FE surface,
   with the face model's shape modes (--shape-modes) and without (a template of one's own); each node's registered
   position against its true corresponding point (report.accuracy.registration_errors: more than 10 mm inside the
   measured border), the registered template's distance to the surface, seconds.
   1b. Faces beyond the face model (needs ../shared/data/ict-facekit, skipped without): on each measured face's
   crop, a person drawn on all the kit's 100 identity modes (the phantom's actors lie in the span of the 30 the
   package vendors and fits), registered with the shape modes and without.
2. Leave one actor out, for each actor: the population's face from the other actors' registrations, its shell
   (the package's default model) unsoftened and softened by --softening along their takes; the held-out actor's
   takes recognised from the others' statistics, and coded at k numbers (relative error, area norm); against the
   actor's own shell softened along only its other expressions' takes, each expression held out in turn.
3. Transfer: each actor's takes (their coordinates in the population basis learned from all, synthesised on the
   template) carried onto the next actor's face, against that actor's true field for the same kit weights: coded
   by least squares, and with the other actors' prior (report.transfer.population_prior, as `facemodes
   transfer-expression --takes` codes them); over the target's whole measured face, over where the source take
   was measured, and onto the source actor's own face.
4. A new actor: registration, carry and projection onto a fitted population basis, seconds.

--scale: what the population fit costs as takes grow (no session needed): the takes' principal directions
(modes.softening_directions of them: fem.modal_basis.principal_directions) and the projection of every take, timed
and their peak memory traced at --takes counts of synthetic takes (low-rank fields on the default template's
nodes), then projected linearly to 1,000 actors x 20 takes; and the softening itself, which depends on the number
of directions only, timed once.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from facemodes import config as cfg
from facemodes.capture import ict_face
from facemodes.coding import model_fit, population as coding_population, projection
from facemodes.fem import modal_basis as fem
from facemodes.fem.laplace_beltrami import vertex_areas
from facemodes.fem.shell_model import ShellModel
from facemodes.io import mesh as meshlib
from facemodes.io.displacements import read_displacements
from facemodes.io.fe_surface import read_filled_flags
from facemodes.io.truth import read_actor, read_take
from facemodes.report.accuracy import correspondence_errors, registration_errors
from facemodes.report.transfer import population_prior
from facemodes.surface import facekit, population, registration

KIT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" / "face.npz"
KS = (20, 50, 100, 200)


def natural(vertices, faces, base, n_modes):
    model = ShellModel.from_config(vertices, faces, base)
    basis = fem.natural_modal_basis(model, 3 * n_modes, "scipy", why="softening needs the rotations")
    K, M = model.assemble()
    return model, basis, K, M


def bases(vertices, faces, base, n_modes, deformations_by_case, softening):
    """{case: basis}: the shell's n_modes natural modes ("plain") and, per case, softened along its deformations."""
    model, nat, K, M = natural(vertices, faces, base, n_modes)
    out = {"plain": fem.soften(nat, K, M, deformations_by_case[next(iter(deformations_by_case))], [0.0], n_modes,
                               model.held_dofs(), model.softening_weighting)[0]}
    for case, d in deformations_by_case.items():
        out[case] = fem.soften(nat, K, M, d, [softening], n_modes, model.held_dofs(), model.softening_weighting)[0]
    return out


def errors(basis, fields, valid, areas, ks):
    return model_fit.errors_by_order(basis.shapes, basis.mass_translational, fields, valid, areas, ks)[0]


def register_all(args, template, actors, out):
    corr, surfaces = {}, {}
    modes = registration.template_shape_modes(template.vertices, args.shape_modes)
    print(f"1. registration of the default template ({len(template.vertices)} nodes) onto each measured face; "
          "error to the true corresponding point over the face > 10 mm inside the measured border, mm")
    print(f"{'actor':8s} {'with shape modes: median p95 dist(median) s':>46s}   {'without: median p95 s':>24s}")
    for a in actors:
        path = Path(args.results) / a / "face.ply"
        v, f = meshlib.read_surface(path)
        filled = read_filled_flags(path)
        surfaces[a] = (v, f, filled)
        row = []
        for shape_modes in (modes, None):
            t0 = time.perf_counter()
            reg = registration.register(template.vertices, template.faces, v, f, template.in_filled_hole, filled,
                                        shape_modes=shape_modes)
            seconds = time.perf_counter() - t0
            e, judged = registration_errors(args.truth, a, reg, template.vertices, v, f)
            row.append((np.median(e[judged]), np.percentile(e[judged], 95), np.median(reg.distance_mm[reg.valid]),
                        seconds))
            if shape_modes is not None:
                corr[a] = reg
        (m, p, d, s), (m0, p0, _, s0) = row
        print(f"{a:8s} {m:22.2f} {p:5.2f} {d:11.3f} {s:6.1f}   {m0:13.2f} {p0:5.2f} {s0:5.1f}")
    meds = [registration_errors(args.truth, a, corr[a], template.vertices, *surfaces[a][:2]) for a in actors]
    allerr = np.concatenate([e[j] for e, j in meds])
    print(f"all actors, with shape modes: median {np.median(allerr):.2f} mm, p95 {np.percentile(allerr, 95):.2f} mm")
    return corr, surfaces


def beyond_the_model(args, template, actors, surfaces):
    """Faces the vendored face model does not span, each on a measured face's crop: a new person (weights N(0, 1)
    on all the kit's 100 identity modes; the package has the first 30, and the phantom's actors lie in their
    span), the measured FE surface's vertices moved to their place on that person's face (their barycentric place
    on the actor's true neutral), and its filled holes kept. The truth is then that person's face at the template
    nodes' places, as for the phantom's actors."""
    if not KIT.is_file():
        print(f"\nfaces beyond the face model: skipped, {KIT} is absent")
        return
    kit = ict_face.kit()
    identity = facekit.load_identity(KIT)
    modes = registration.template_shape_modes(template.vertices, args.shape_modes)
    print(f"\n1b. faces beyond the face model ({len(identity)} identity modes; {args.shape_modes} fitted), each on "
          "an actor's measured crop; error to the true corresponding point, mm")
    print(f"{'crop':8s} {'with shape modes: median p95 s':>32s}   {'without: median p95':>20s}")
    together = []
    for n, a in enumerate(actors):
        v, f, filled = surfaces[a]
        actor = read_actor(args.truth, a)
        tri, bary, _ = meshlib.closest_points(actor["vertices"], kit.faces, v)
        person_face_frame = kit.neutral + np.tensordot(np.random.default_rng([7, n]).standard_normal(len(identity)),
                                                       identity, axes=1)
        person = registration.umeyama(actor["vertices_face_frame"], actor["vertices"], scaling=False).apply(
            person_face_frame)  # in the camera's frame, where the actor sat
        moved = np.einsum("nj,njc->nc", bary, person[kit.faces[tri]])
        row = []
        for shape_modes in (modes, None):
            t0 = time.perf_counter()
            reg = registration.register(template.vertices, template.faces, moved, f, template.in_filled_hole,
                                        filled, shape_modes=shape_modes)
            seconds = time.perf_counter() - t0
            errors, judged = correspondence_errors(person, reg, template.vertices, moved, f)
            row.append((np.median(errors[judged]), np.percentile(errors[judged], 95), seconds))
            if shape_modes is not None:
                together.append(errors[judged])
        (m, p, s), (m0, p0, _) = row
        print(f"{a:8s} {m:18.2f} {p:5.2f} {s:6.1f}   {m0:13.2f} {p0:5.2f}")
    e = np.concatenate(together)
    print(f"all crops, with shape modes: median {np.median(e):.2f} mm, p95 {np.percentile(e, 95):.2f} mm")


def carried(args, corr, surfaces, actors):
    takes = {}
    for a in actors:
        d = read_displacements(Path(args.results) / a / "displacements.h5")
        on, ok = population.carry(corr[a], surfaces[a][1], d.displacement, d.valid)
        takes[a] = (on, ok, [f"{a}/{t}" for t in d.takes], d)
    return takes


def leave_one_actor_out(args, base, template, corr, surfaces, takes, actors):
    ks = [k for k in KS if k <= args.n_modes]
    print(f"\n2. leave one actor out: shell of the others' mean face, unsoftened and softened by {args.softening} "
          f"along their takes; coded at k = {ks} (median relative error, area norm)")
    rows, recognised, total = [], 0, 0
    for h in actors:
        train = [a for a in actors if a != h]
        face = population.population_face([corr[a] for a in train])
        areas = vertex_areas(face, template.faces)
        d_train = np.concatenate([takes[a][0] for a in train])
        b = bases(face, template.faces, base, args.n_modes, {"softened": d_train}, args.softening)
        on, ok, names, own = takes[h]
        result = {}
        for case in ("plain", "softened"):
            result[case] = np.median(errors(b[case], on, ok, areas, ks), axis=0)
        # Recognition in the softened population basis, from the other actors' statistics.
        basis = b["softened"]
        coords = {a: projection.project(basis.shapes, basis.mass_translational, takes[a][0], takes[a][1]).coordinates
                  for a in actors}
        train_names = [n for a in train for n in takes[a][2]]
        k = coding_population.RECOGNITION_COORDINATES
        predicted = coding_population.classify_pooled(np.concatenate([coords[a][:, :k] for a in train]),
                                                      [n.split("/")[1] for n in train_names], coords[h][:, :k])
        truth = np.array([n.split("/")[1] for n in names])
        recognised += int((predicted == truth).sum())
        total += len(truth)
        # The actor's own shell softened along its other expressions only, each expression held out.
        v, f, _ = surfaces[h]
        own_areas = vertex_areas(v, f)
        expr = np.array(own.expressions)
        cases = {e: np.where(own.valid[expr != e][..., None], own.displacement[expr != e], 0.0) for e in set(expr)}
        ob = bases(v, f, base, args.n_modes, cases, args.softening)
        own_errors = np.concatenate([errors(ob[e], own.displacement[expr == e], own.valid[expr == e], own_areas, ks)
                                     for e in sorted(set(expr))])
        own_plain = errors(ob["plain"], own.displacement, own.valid, own_areas, ks)
        result["own softened (other expressions)"] = np.median(own_errors, axis=0)
        result["own plain"] = np.median(own_plain, axis=0)
        rows.append(result)
        print(f"{h}: recognised {100 * np.mean(predicted == truth):.0f} % of {len(truth)} takes; " + "; ".join(
            f"{case} " + " ".join(f"{100 * x:.0f}" for x in r) + " %" for case, r in result.items()))
    print(f"recognition of the held-out actors' takes: {100 * recognised / total:.1f} % of {total}")
    for case in rows[0]:
        med = np.median([r[case] for r in rows], axis=0)
        print(f"median over actors, {case:32s}: " + ", ".join(f"{100 * x:.1f} % at k = {k}" for x, k in zip(med, ks)))


def transfer(args, base, template, corr, surfaces, takes, actors):
    print("\n3. transfer: each actor's takes, their coordinates in the population basis (all actors, softened) "
          "synthesised on the template, onto the next actor's face (and onto its own), against that face's true "
          "field for the same weights (relative error, area norm)")
    face = population.population_face([corr[a] for a in actors])
    d_all = np.concatenate([takes[a][0] for a in actors])
    basis = bases(face, template.faces, base, args.n_modes, {"softened": d_all}, args.softening)["softened"]
    names = [n for a in actors for n in takes[a][2]]
    ok_all = np.concatenate([takes[a][1] for a in actors])
    coordinates = projection.project(basis.shapes, basis.mass_translational, d_all, ok_all).coordinates
    rig_face_R = read_actor_pose(args.truth)
    kit = ict_face.kit()
    cases = ("least squares", "with the other actors' prior")
    wheres = ("the next actor's measured face", "it, where the source take was measured", "its own measured face")
    errs = {(case, where): [] for case in cases for where in wheres}
    shares = []
    for i, a in enumerate(actors):
        on, ok, a_names, _ = takes[a]
        prior = population_prior(basis.shapes, basis.mass_translational, basis.frequency_hz, names, d_all, ok_all, a)
        fields = {cases[0]: projection.synthesize(basis.shapes, coordinates[[names.index(n) for n in a_names]]),
                  cases[1]: projection.synthesize(basis.shapes, projection.project(
                      basis.shapes, basis.mass_translational, on, ok, prior=prior).coordinates)}
        for target in (actors[(i + 1) % len(actors)], a):
            v, f, filled = surfaces[target]
            true_b = read_actor(args.truth, target)["vertices"]
            fi, w, _ = meshlib.closest_points(true_b, kit.faces, v)
            areas = vertex_areas(v, f)
            fi_t, w_t, _ = meshlib.closest_points(corr[target].vertices, corr[target].faces, v)
            source_ok = np.einsum("nj,tnj->tn", w_t, ok[:, corr[target].faces[fi_t]].astype(float)) > 0.999
            for case, field in fields.items():
                moved, valid = population.onto_actor(corr[target], field, v)
                for t, name in enumerate(a_names):
                    expression, take = name.split("/")[1:]
                    weights = read_take(args.truth, a, expression, take)["expression_weights"]
                    true = np.einsum("nj,njc->nc", w, (ict_face.displacement(weights) @ rig_face_R.T)[kit.faces[fi]])
                    where = {wheres[0]: valid & ~filled, wheres[1]: valid & ~filled & source_ok[t]}
                    if target == a:
                        where = {wheres[2]: valid & ~filled}
                    elif case == cases[0]:
                        shares.append((areas * where[wheres[1]]).sum() / (areas * where[wheres[0]]).sum())
                    for key, judged in where.items():
                        e2 = (areas * judged * ((moved[t] - true) ** 2).sum(1)).sum()
                        errs[case, key].append(np.sqrt(e2 / (areas * judged * (true**2).sum(1)).sum()))
    for (case, where), e in errs.items():
        print(f"{case:30s} onto {where:38s}: median {100 * np.median(e):5.1f} %, p90 "
              f"{100 * np.percentile(e, 90):5.1f} % ({len(e)} takes)")
    print(f"the source take was measured on {100 * np.median(shares):.0f} % of the next actor's measured face "
          f"(median over the takes, by area)")


def read_actor_pose(truth):
    from facemodes.io.truth import read_face_pose

    return read_face_pose(truth)[0]


def new_actor(args, base, template, corr, surfaces, takes, actors):
    print("\n4. a new actor added to a fitted population: registration, carry, projection")
    face = population.population_face([corr[a] for a in actors[:-1]])
    d = np.concatenate([takes[a][0] for a in actors[:-1]])
    basis = bases(face, template.faces, base, args.n_modes, {"softened": d}, args.softening)["softened"]
    a = actors[-1]
    v, f, filled = surfaces[a]
    t0 = time.perf_counter()
    modes = registration.template_shape_modes(template.vertices, args.shape_modes)
    reg = registration.register(template.vertices, template.faces, v, f, template.in_filled_hole, filled,
                                shape_modes=modes)
    own = read_displacements(Path(args.results) / a / "displacements.h5")
    on, ok = population.carry(reg, f, own.displacement, own.valid)
    projection.project(basis.shapes, basis.mass_translational, on, ok)
    print(f"{a}: {time.perf_counter() - t0:.1f} s for {len(own.takes)} takes")


def scale(args):
    import tracemalloc

    with tempfile.TemporaryDirectory() as tmp:
        template = registration.template_file(Path(tmp) / "template.ply", args.nodes)
    base = cfg.validate({})
    model, nat, K, M = natural(template.vertices, template.faces, base, args.n_modes)
    n = len(template.vertices)
    rng = np.random.default_rng(0)
    shapes = rng.normal(size=(60, n * 3)) * np.geomspace(1.0, 0.01, 60)[:, None]
    print(f"--scale: {n} nodes, softened along at most {args.directions} directions, {args.n_modes} modes")
    rows = []
    for r in args.takes:
        takes = (rng.normal(size=(r, 60)) @ shapes).reshape(r, n, 3)
        tracemalloc.start()
        t0 = time.perf_counter()
        directions, _ = fem.principal_directions(takes, nat.mass_translational, True, args.directions)
        t1 = time.perf_counter()
        projection.project(nat.shapes[:args.n_modes], nat.mass_translational, takes, np.ones(takes.shape[:2], bool))
        t2 = time.perf_counter()
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        held = takes.nbytes / 2**20
        rows.append((r, t1 - t0, t2 - t1, peak, held))
        print(f"{r:6d} takes: principal directions {t1 - t0:6.1f} s, projection {t2 - t1:6.1f} s, peak traced "
              f"memory {peak:7.0f} MiB (the takes themselves {held:6.0f} MiB)")
    t0 = time.perf_counter()
    fem.soften(nat, K, M, directions.reshape(-1, n, 3), [0.9], args.n_modes, model.held_dofs(), "uniform")
    soften_s = time.perf_counter() - t0
    r = np.array([x[0] for x in rows], float)
    target = 1000 * 20
    fit = lambda col: np.polyfit(r, [x[col] for x in rows], 1)
    project_to = lambda col: float(np.polyval(fit(col), target))
    print(f"softening along {len(directions)} directions: {soften_s:.1f} s (whatever the number of takes)")
    print(f"projected to 1,000 actors x 20 takes ({target} takes), linear in the takes: principal directions "
          f"{project_to(1):.0f} s, projection {project_to(2):.0f} s, peak memory {project_to(3) / 1024:.1f} GiB "
          f"(takes {project_to(4) / 1024:.1f} GiB); each actor's registration and carry are its own SLURM jobs")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--results", help="a workflow run's results/ folder")
    p.add_argument("--truth", help="the session's truth.h5")
    p.add_argument("--scale", action="store_true", help="the population fit's cost against the number of takes")
    p.add_argument("--takes", type=int, nargs="+", default=[1000, 2000, 4000])
    p.add_argument("--directions", type=int, default=cfg.default("modes.softening_directions"))
    p.add_argument("--nodes", type=int, default=3000, help="template node count")
    p.add_argument("--shape-modes", type=int, default=cfg.default("registration.shape_modes"))
    p.add_argument("--n-modes", type=int, default=200)
    p.add_argument("--softening", type=float, default=0.9)
    p.add_argument("--only", choices=["registration", "beyond", "population", "transfer", "new-actor"], nargs="+",
                   default=["registration", "beyond", "population", "transfer", "new-actor"])
    args = p.parse_args()
    if args.scale:
        return scale(args)
    if not args.results or not args.truth:
        p.error("--results and --truth, or --scale")
    base = cfg.validate({})
    actors = sorted(d.name for d in Path(args.results).iterdir() if (d / "face.ply").is_file()
                    and (d / "displacements.h5").is_file() and d.name != population.POPULATION)
    with tempfile.TemporaryDirectory() as tmp:
        template = registration.template_file(Path(tmp) / "template.ply", args.nodes)
    corr, surfaces = register_all(args, template, actors, None)
    if "beyond" in args.only:
        beyond_the_model(args, template, actors, surfaces)
    takes = carried(args, corr, surfaces, actors)
    if "population" in args.only:
        leave_one_actor_out(args, base, template, corr, surfaces, takes, actors)
    if "transfer" in args.only:
        transfer(args, base, template, corr, surfaces, takes, actors)
    if "new-actor" in args.only:
        new_actor(args, base, template, corr, surfaces, takes, actors)


if __name__ == "__main__":
    main()
