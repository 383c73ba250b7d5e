"""Expression coding on the phantom's true displacements, and the projection's speed.

    python bench/coding.py [--nodes 3000] [--modes 100] [--actors 2] [--takes 5] [--face ict|procedural]
    python bench/coding.py --speed          # 1,000 takes of a 10,000-node actor on 200 modes
    python bench/coding.py --flat           # control: the face's outline flattened, uniform 1 mm, normal parts only
    python bench/coding.py --reference      # also the best generic smooth basis (Laplace-Beltrami eigenfunctions)
    python bench/coding.py --real [--model fitted.yaml ...] [--fit] [--per-field] [--figure curves.png]
                                            # real expression shapes (ICT-FaceKit, ../shared/data), area norm
    python bench/coding.py --real --stiffness-map [--map-exponents 0.5 ...]
                                            # E mapped from the actor's other expressions, cross-validated
    python bench/coding.py --real --softening 0.95 0.98 ... [--weighting variance uniform] [--subspace-modes 600]
                                            [--mirrored] [--both-sides] [--fit] [--figure curves.png]
                                            # the shell softened along the actor's other expressions (fem.soften),
                                            # each expression held out with every kit shape it is made of;
                                            # --mirrored: along their mirror images too; --both-sides: a
                                            # one-sided shape held out with its other side; --fit:
                                            # fit-model's softening trial over those s, held out the same way
    python bench/coding.py --real --softening 0.9 ... --trial-only
                                            # fit-model's basis trial alone (no table): its choice, held out
    python bench/coding.py --real --learned-reference 0 10 20 30 40 1000
                                            # what the others teach: the other expressions' principal components
                                            # and the reference, held out the same way; no shell involved

Prints, per actor: the relative reconstruction error (mass norm) with k natural modes and with k semantic modes
(in-sample, and held out: each take coded with the means of the other takes), the error of the natural modes on
the fields' parts normal to the skin and along it, and the leave-one-take-out recognition accuracy. --reference
adds what the smoothest generic basis reaches on the same fields and in the same mass norm: the Laplace-Beltrami
eigenfunctions of the surface (cotangent Laplacian, zero on the border), k of them per component (3 k numbers);
a field these do not code compactly is one no smooth basis codes compactly. --speed times the projection alone (after loading).

--face ict (default): the real-face phantom's actors (facemodes.capture.ict_face, phantom seed 0, as `facemodes phantom` makes them):
each actor's true neutral repaired to --nodes as the raw kit is (facekit.fe_surface: the repair stage, eyes and mouth
closed), its true takes of every expression at the FE nodes (invalid in the closed openings and further than
repair.max_distance_mm from the neutral, as the transfer stage has them), the package
default model; also the natural modes' error in the area norm. --face procedural (the default of --flat):
facemodes.capture.face's analytic face and facemodes.capture.expressions' fields.
"""

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from facemodes import config
from facemodes.capture import expressions, face
from facemodes.coding import projection as coding, model_fit
from facemodes.fem import modal_basis as fem
from facemodes.fem import shell_model
from facemodes.io.fragment import read_fragment
from facemodes.io.mesh import vertex_normals


def speed(n_nodes=10000, n_modes=200, takes=1000):
    rng = np.random.default_rng(0)
    M = sp.diags(np.repeat(rng.uniform(0.5, 1.5, n_nodes), 3) * 1e-9, format="csr")
    shapes = rng.standard_normal((n_modes, n_nodes, 3))
    fields = rng.standard_normal((takes, n_nodes, 3))
    for label, valid in (("complete fields", None), ("one shared mask (30 % masked)", rng.random(n_nodes) > 0.3)):
        started = time.perf_counter()
        coding.project(shapes, M, fields, valid)
        print(f"projection of {takes} takes, {n_nodes} nodes, {n_modes} modes, {label}: "
              f"{time.perf_counter() - started:.2f} s")


KIT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" / "face.npz"
OLD_DEFAULT = model_fit.PACKAGE_0_2_MODEL


def describe(cfg):
    """A model in a few words: thickness, its regions, the stiffness regions, the border."""
    t = cfg["thickness"]
    words = [f"{t['default_mm']:.3g} mm"]
    words += [f"{r['thickness_mm']:.3g} mm" for r in t["regions"]]
    words += [f"E x {r['stiffness_factor']:.2g}" for r in cfg["material"].get("regions", [])]
    if t["regions"] or cfg["material"].get("regions"):
        words[-1] += " about the mouth"
    return ", ".join(words + [cfg["modes"]["boundary"]])


def real(args):
    """The coding error on the ICT-FaceKit's real expression shapes, in the area norm (the same for every model)."""
    from facemodes.surface import facekit

    if not KIT.is_file():
        raise SystemExit(f"{KIT}: the ICT-FaceKit data is absent (../shared/data beside the repository)")
    started = time.perf_counter()
    kit = facekit.fe_fields(KIT, target_nodes=args.nodes, takes=args.takes)
    v, f, d, valid, expr = kit.vertices, kit.faces, kit.displacement, kit.valid, kit.expressions
    areas = model_fit.vertex_areas(v, f)
    ks = [k for k in (10, 20, 50, 100, 200) if k <= args.modes]
    share = model_fit.normal_share(v, f, d, valid, areas)
    print(f"ICT-FaceKit narrow face area, repaired to {len(v)} nodes ({kit.in_filled_hole.sum()} in the closed "
          f"openings, invalid), {len(kit.takes)} fields ({len(facekit.COMBINATIONS)} combinations x {args.takes} "
          f"takes, {len(kit.takes) - len(facekit.COMBINATIONS) * args.takes} single shapes), {args.modes} modes; "
          f"{time.perf_counter() - started:.0f} s to make them")
    print(f"normal share of the energy (area norm): median {100 * np.median(share):.0f} %, "
          f"range {100 * share.min():.0f}-{100 * share.max():.0f} %")
    base = config.load()
    if args.stiffness_map:
        return stiffness_map_held_out(args, v, f, d, valid, expr, areas, ks, base)
    uniform = {f"uniform {t:g} mm shell ({describe(c)})": c for t, c in uniform_shells(base, args.thickness)}
    if args.softening:
        return softened_held_out(args, kit, areas, ks, base, uniform)
    if args.learned_reference:
        return learned_held_out(args, kit, areas, ks)
    models = {"old default (1 mm, upper 3 mm, clamped)": model_fit.apply_fragment(base, OLD_DEFAULT),
              f"package default ({describe(base)})": base, **uniform}
    for path in args.model or []:
        cfg = model_fit.apply_fragment(base, read_fragment(path))
        if cfg["modes"]["softening"] > 0:
            raise SystemExit(f"{path}: softened along takes (modes.softening {cfg['modes']['softening']:g}); "
                             "measure softenings with --softening, which holds expressions out")
        models[f"model {path} ({describe(cfg)})"] = cfg
    if args.fit:
        # No softening trial here: the fit leaves expressions out by name, and a kit combination's single shapes
        # would stay seen; --softening measures it with them held out too.
        fit = model_fit.fit_model(v, f, d, valid, expr, base, ks=[k for k in (20, 50, 100, 200) if k <= args.modes],
                                  n_modes=args.modes, boundaries=args.boundaries.split(","),
                                  max_evaluations=args.max_evaluations, softenings=(), log=print)
        print(f"fitted: {fit.params}; leave-one-expression-out median error " + ", ".join(
            f"k={k} {100 * e:.1f} %" for k, e in fit.cross_validated.items()))
        print("fragment: " + repr(fit.fragment))
        models[f"fitted ({describe(fit.config)})"] = fit.config
    header = "k = " + " ".join(f"{k:>6d}" for k in ks)
    lb, lb_m = model_fit.laplace_beltrami_basis(v, f, max(ks), "dirichlet")
    table = {"Laplace-Beltrami reference (Dirichlet)": (lb, lb_m)}
    for label, cfg in models.items():
        t = time.perf_counter()
        b = fem.build_modal_basis(v, f, cfg, n_modes=args.modes, solver="scipy")
        table[label] = (b.shapes, b.mass_translational)
        print(f"{label}: solved in {time.perf_counter() - t:.0f} s")
    # How many numbers the reference and the package default need for the issue's targets (25 % and 12 % median).
    counts = [50, 100, 150, 200, 300, 400, 600, 900]
    big, big_m = model_fit.laplace_beltrami_basis(v, f, max(counts), "dirichlet")
    reach = np.median(model_fit.errors_by_order(big, big_m, d, valid, areas, counts)[0], axis=0)
    print("Laplace-Beltrami reference by mode order, median: " + ", ".join(
        f"{k} numbers {100 * e:.1f} %" for k, e in zip(counts, reach)))
    # The coding issue's own counts: whole eigenfunctions, 17 and 67 per component, on its combinations.
    combo = np.array([e in facekit.COMBINATIONS for e in expr])
    per_take = model_fit.errors_by_order(big, big_m, d[combo], valid[combo], areas, [51, 201])[0]
    issue = np.median(per_take, axis=0)
    print(f"Laplace-Beltrami reference on the {combo.sum()} combination takes alone, 17 and 67 eigenfunctions per "
          f"component: 51 numbers {100 * issue[0]:.1f} %, 201 numbers {100 * issue[1]:.1f} %")
    # A median over 8 combinations depends on which shapes make each one: say how far apart they are.
    names = np.array(expr)[combo]
    print("  per combination (median over its takes), 51 / 201 numbers: " + ", ".join(
        f"{c} {100 * np.median(per_take[names == c, 0]):.1f} / {100 * np.median(per_take[names == c, 1]):.1f} %"
        for c in facekit.COMBINATIONS))
    if args.reach:
        b = fem.build_modal_basis(v, f, base, n_modes=max(counts), solver="scipy")
        reach = np.median(model_fit.errors_by_order(b.shapes, b.mass_translational, d, valid, areas, counts)[0],
                          axis=0)
        print("package default by mode order, median: " + ", ".join(
            f"{k} numbers {100 * e:.1f} %" for k, e in zip(counts, reach)))
    print(f"median relative error, area norm (%), over the {len(d)} fields (and, in brackets, over the "
          f"{combo.sum()} combination takes alone); numbers per take = k")
    curves = {}
    for label, (S, M) in table.items():
        rel, rms = model_fit.errors_by_order(S, M, d, valid, areas, ks)
        largest = model_fit.errors_by_largest(S, M, d, valid, areas, ks)
        actor = model_fit.errors_by_actor_set(S, M, d, valid, areas, ks, expr)
        curves[label] = rel
        print(f"{label}")
        print(f"  {header}")
        for name, e in (("by mode order", rel), ("largest k/2 + their indices", largest),
                        ("actor's k (other expressions)", actor)):
            print(f"  {name:30s}" + " ".join(f"{100 * np.median(e[:, j]):6.1f}" for j in range(len(ks))))
            print(f"  {'  combinations alone':30s}" + " ".join(f"{100 * np.median(e[combo, j]):6.1f}"
                                                           for j in range(len(ks))))
        print(f"  {'RMS error by mode order, mm':30s}" + " ".join(f"{np.median(rms[:, j]):6.2f}"
                                                               for j in range(len(ks))))
        if label != "Laplace-Beltrami reference (Dirichlet)":
            n_expr = len(facekit.COMBINATIONS)
            route = model_fit.semantic_held_out(S, M, d[combo], valid[combo], areas, list(np.array(expr)[combo]),
                                                [10], 10 - n_expr)[:, 0]
            print(f"  semantic route on the {combo.sum()} combination takes, leave one take out, 10 numbers "
                  f"({n_expr} means + {10 - n_expr} variation modes): median {100 * np.median(route):.1f} % "
                  f"(max {100 * route.max():.1f})")
        if args.per_field:
            for t, name in enumerate(kit.takes):
                print(f"    {name:24s} normal {100 * share[t]:3.0f} %  " + " ".join(
                    f"{100 * rel[t, j]:6.1f}" for j in range(len(ks))) + "  RMS mm " + " ".join(
                    f"{rms[t, j]:5.2f}" for j in range(len(ks))))
    if args.figure:
        # The reference last, as the report's figure draws it.
        order = [label for label in curves if label != "Laplace-Beltrami reference (Dirichlet)"]
        model_fit.plot_comparison(ks, {**{label: curves[label] for label in order},
                                       "Laplace-Beltrami reference": curves["Laplace-Beltrami reference (Dirichlet)"]},
                                  args.figure, title=f"ICT-FaceKit, {len(d)} fields: coding error against k")
        print(f"wrote {args.figure}")


def stiffness_map_held_out(args, v, f, d, valid, expr, areas, ks, base):
    """The stiffness map (model_fit.stiffness_map, on the package default), cross-validated: the expressions in
    --folds groups; each group's fields coded by the model whose map the other groups' fields made, beside the
    package default and the reference on the same fields."""
    names = sorted(set(expr))
    group = dict(zip(np.random.default_rng(0).permutation(names), np.arange(len(names)) % args.folds))
    folds = np.array([group[e] for e in expr])
    default = fem.build_modal_basis(v, f, base, n_modes=args.modes, solver="scipy")
    lb, lb_m = model_fit.laplace_beltrami_basis(v, f, max(ks), "dirichlet")
    held = {"package default": model_fit.errors_by_order(default.shapes, default.mass_translational, d, valid, areas,
                                                         ks)[0],
            "Laplace-Beltrami reference": model_fit.errors_by_order(lb, lb_m, d, valid, areas, ks)[0]}
    for exponent in args.map_exponents:
        held[f"default + stiffness map, exponent {exponent:g}"] = model_fit.stiffness_map_held_out(
            v, f, d, valid, folds, base, default, ks, args.modes, args.map_k, exponent)
    print(f"stiffness map from the other expressions' fields ({args.folds} groups of expressions, each coded by "
          f"the map the others made; residual at k = {args.map_k}), median relative error, area norm (%), all "
          f"{len(d)} fields held out once:")
    print("  " + " " * 44 + " ".join(f"{k:>6d}" for k in ks))
    for label, e in held.items():
        print(f"  {label:44s}" + " ".join(f"{100 * np.median(e[:, j]):6.1f}" for j in range(len(ks))))


def uniform_shells(base, thicknesses):
    """(thickness, configuration) of a uniform shell per thickness in mm: the package default's border and
    material, no thickness or stiffness regions."""
    return [(t, model_fit.apply_fragment(base, {"thickness": {"default_mm": float(t), "upper_mm": None,
                                                              "regions": []}, "material": {"regions": []}}))
            for t in thicknesses or []]


def softened_held_out(args, kit, areas, ks, base, others=None):
    """The package default, and the models in `others` ({label: configuration}), softened along the actor's other
    expressions (fem.soften), each expression coded by the model that the fields sharing none of its kit shapes made
    (facekit.unseen_by), beside the package default and the reference on the same fields."""
    from facemodes.surface import facekit

    v, f, d, valid, expr = kit.vertices, kit.faces, kit.displacement, kit.valid, kit.expressions
    training = lambda e: facekit.unseen_by(expr, e, both_sides=args.both_sides)
    if args.trial_only:
        return basis_trial(args, kit, base, training)
    rows = {}
    for name, cfg in {"package default": base, **(others or {})}.items():
        started = time.perf_counter()
        natural = fem.build_modal_basis(v, f, cfg, n_modes=args.subspace_modes, solver="scipy")
        model = shell_model.ShellModel.from_config(v, f, cfg)
        K, M = model.assemble()
        rows[name] = model_fit.errors_by_order(natural.shapes[: max(ks)], natural.mass_translational, d, valid,
                                               areas, ks)[0]
        short = "default" if name == "package default" else name.split(" (")[0]
        plane = model.mirror_plane() if args.mirrored else None
        if plane:
            print(f"{name}: mirror plane normal {np.round(plane.normal, 4).tolist()}, its reflected nodes "
                  f"{plane.residual_mm:.2f} mm from the surface (median)")
        for weighting in args.weighting:
            for mirror in [None, plane] if args.mirrored else [None]:
                by_s = model_fit.softened_held_out(natural, K, M, d, valid, expr, training, args.softening, ks,
                                                   held=model.held_dofs(), weighting=weighting, mirror=mirror)
                rows.update({f"{short} softened, s = {s:g}" + (f", {weighting}" if len(args.weighting) > 1 else "")
                             + (", mirrored" if mirror else ""): e for s, e in by_s.items()})
        print(f"{name}: {len(set(expr))} expressions held out in turn, {time.perf_counter() - started:.0f} s")
    lb, lb_m = model_fit.laplace_beltrami_basis(v, f, max(ks), "dirichlet")
    rows["Laplace-Beltrami reference"] = model_fit.errors_by_order(lb, lb_m, d, valid, areas, ks)[0]  # last
    combo = np.array([e in facekit.COMBINATIONS for e in expr])
    width = max(46, *map(len, rows))
    print(f"softened along the other expressions' fields ({args.subspace_modes} natural modes and the fields "
          f"sharing no kit shape{', nor its other side,' if args.both_sides else ''} with the one held out), median "
          f"relative error, area norm (%), all {len(d)} fields held out (and, in brackets, the {combo.sum()} "
          f"combination takes alone):")
    print_held_out(rows, combo, ks, width)
    if args.mirrored:  # where the mirror images help: a one-sided shape whose other side the model learned from
        one_sided = np.array([e[-2:] in ("_L", "_R") for e in expr])
        print(f"the {one_sided.sum()} one-sided shapes (and, in brackets, the {(~one_sided).sum()} other fields):")
        print_held_out(rows, ~one_sided, ks, width, one_sided)
    if args.fit:
        basis_trial(args, kit, base, training)
    if args.figure:
        model_fit.plot_comparison(ks, {label.replace(" softened", " softened, held out"): e
                                       for label, e in rows.items()},
                                  args.figure, title=f"ICT-FaceKit, {len(d)} fields, each expression held out")
        print(f"wrote {args.figure}")


def basis_trial(args, kit, base, training):
    """fit-model's own basis trial on the package default, the kit's shapes held out too (`training`): what it
    chooses, and the chosen and the generic basis' held-out medians over the expressions."""
    fit_ks = [k for k in (20, 50, 100, 200) if k <= args.modes]
    started = time.perf_counter()
    _, trial = model_fit.fit_softening(kit.vertices, kit.faces, kit.displacement, kit.valid, kit.expressions, base,
                                       fit_ks, args.modes, args.softening, unseen=training)
    fmt = lambda m: ", ".join(f"k={k} {100 * e:.1f} %" for k, e in m.items())
    for label, m in trial["candidates"].items():
        wins = trial["wins"].get(label)
        print(f"  {label}: {fmt(m)}" + (f"; at or below the generic basis on {'/'.join(map(str, wins.values()))}"
                                          f" of {trial['expressions']}" if wins else ""))
    print(f"fit-model's basis trial ({trial['weighting']} weighting; the least mean error over k = {fit_ks} among "
          f"the candidates at or below the generic basis in the median and on at least {trial['wins_needed']} of "
          f"the {trial['expressions']} expressions; {time.perf_counter() - started:.0f} s): chose "
          f"{trial['chosen']}; held out, median {fmt(trial['held_out'])}; the generic basis {fmt(trial['reference'])}")


def learned_held_out(args, kit, areas, ks):
    """What the other expressions teach, no shell involved: their fields' principal components and the reference's
    eigenfunctions (model_fit.learned_reference), each expression coded by what the fields sharing none of its kit
    shapes make."""
    from facemodes.surface import facekit

    v, f, d, valid, expr = kit.vertices, kit.faces, kit.displacement, kit.valid, kit.expressions
    started = time.perf_counter()
    lb, _ = model_fit.laplace_beltrami_basis(v, f, max(ks), "dirichlet")
    held = model_fit.learned_reference_held_out(lb, areas, d, valid, expr, lambda e: facekit.unseen_by(expr, e),
                                                args.learned_reference, ks)
    combo = np.array([e in facekit.COMBINATIONS for e in expr])
    print(f"the other expressions' first p principal components (area norm; the fields sharing no kit shape with "
          f"the one held out), then the Laplace-Beltrami reference, k numbers in all: median relative error, area "
          f"norm (%), all {len(d)} fields held out (and, in brackets, the {combo.sum()} combination takes alone); "
          f"{time.perf_counter() - started:.0f} s")
    print_held_out({"Laplace-Beltrami reference" if p == 0 else f"p = {p} components + the reference": e
                    for p, e in held.items()}, combo, ks, 36)


def print_held_out(rows, combo, ks, width, among=None):
    """A held-out table: per row, the median error (%) at each k over the fields `among` (default all) and, in
    brackets, over `combo`."""
    among = slice(None) if among is None else among
    print("  " + " " * width + " ".join(f"{k:>13d}" for k in ks))
    for label, e in rows.items():
        print(f"  {label:{width}s}" + " ".join(f"{100 * np.median(e[among, j]):6.1f} ({100 * np.median(e[combo, j]):4.1f})"
                                             for j in range(len(ks))))


PHANTOM_SEED = 0  # the phantom's default seed (config phantom.seed): actors 1, 2, ... as `facemodes phantom` makes them


def procedural_actor(args, seed):
    """The procedural face of actor `seed` and its takes: (vertices, faces, names, fields, valid, None)."""
    shape = face.actor_shape(seed)
    v, f = face.face_mesh(args.nodes, shape)
    names, fields = [], []
    for e in expressions.EXPRESSIONS:
        for t in range(args.takes):
            names.append(e)
            fields.append(expressions.displacement(v, e, shape, actor_seed=seed, take=t))
    fields = np.array(fields)
    return v, f, names, fields, np.ones(fields.shape[:2], bool), None


def ict_actor(args, seed):
    """The real-face phantom's actor `seed`: its FE surface made from its true neutral, its true takes at the FE
    nodes, the nodes in the closed openings invalid: (vertices, faces, names, fields, valid, description)."""
    from facemodes.capture import ict_face
    from facemodes.surface import facekit
    from facemodes.capture.phantom import closest_points

    started = time.perf_counter()
    vertices, faces = ict_face.actor_mesh(PHANTOM_SEED, seed)
    fixed = facekit.fe_surface(vertices, faces, args.nodes, name=f"actor{seed}")
    takes = ict_face.take_displacements(fixed.vertices, PHANTOM_SEED, seed, ict_face.EXPRESSIONS, args.takes)
    names = [e for e in takes for _ in range(args.takes)]
    fields = np.concatenate([takes[e] for e in takes])
    # Valid as the transfer stage (repair.transfer) has it: not in a fill, within max_distance_mm of the neutral.
    distance, _, _ = closest_points(fixed.vertices, vertices, faces)
    near = np.abs(distance) <= config.load()["repair"]["max_distance_mm"]
    node_ok = ~fixed.in_filled_hole & near
    valid = np.repeat(node_ok[None], len(fields), axis=0)
    fields[~valid] = 0.0
    about = (f"real face (ICT-FaceKit), actor {seed}: neutral repaired to {len(fixed.vertices)} nodes "
             f"({fixed.in_filled_hole.sum()} in the closed openings and {(~near & ~fixed.in_filled_hole).sum()} "
             f"further than the transfer's distance from the neutral, invalid), {len(takes)} expressions x "
             f"{args.takes} takes; {time.perf_counter() - started:.0f} s to make them")
    return fixed.vertices, fixed.faces, names, fields, valid, about


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--nodes", type=int, default=3000)
    p.add_argument("--modes", type=int, default=100)
    p.add_argument("--actors", type=int, default=2)
    p.add_argument("--takes", type=int, default=5)
    p.add_argument("--speed", action="store_true")
    p.add_argument("--face", choices=["procedural", "ict"], default=None,
                   help="the phantom's face: ict (the real face, facemodes.capture.ict_face; the default) or procedural "
                        "(analytic; the default of --flat, the control case)")
    p.add_argument("--real", action="store_true", help="the ICT-FaceKit's real expression shapes (area norm)")
    p.add_argument("--model", nargs="*", help="--real: also these fitted model fragments (facemodes fit-model)")
    p.add_argument("--fit", action="store_true", help="--real: run the fit on the kit's fields too (with "
                   "--softening: fit-model's softening trial over those s, the kit's shapes held out)")
    p.add_argument("--trial-only", action="store_true", help="--softening: fit-model's basis trial alone, without "
                   "the table of each softening (the trial measures them again)")
    p.add_argument("--max-evaluations", type=int, default=12, help="--fit: models solved per border condition")
    p.add_argument("--boundaries", default="clamped,mixed,free", help="--fit: border conditions to try")
    p.add_argument("--reach", action="store_true", help="--real: also the package default at 300-900 modes")
    p.add_argument("--figure", type=Path, help="--real: the median error curves as a PNG")
    p.add_argument("--per-field", action="store_true", help="--real: every field's line too")
    p.add_argument("--stiffness-map", action="store_true",
                   help="--real: only the stiffness map from the actor's other expressions, cross-validated")
    p.add_argument("--folds", type=int, default=5, help="--stiffness-map: groups of expressions")
    p.add_argument("--map-k", type=int, default=50, help="--stiffness-map: the residual's mode count")
    p.add_argument("--map-exponents", type=float, nargs="*", default=[0.5], help="--stiffness-map: exponents")
    p.add_argument("--softening", type=float, nargs="*",
                   help="--real: only the shell softened along the other expressions (fem.soften), these s")
    p.add_argument("--subspace-modes", type=int, default=600, help="--softening: natural modes in its space")
    p.add_argument("--weighting", nargs="+", choices=fem.SOFTENING_WEIGHTINGS, default=["normalized"],
                   help="--softening: how it is shared among the takes' directions (modes.softening_weighting)")
    p.add_argument("--mirrored", action="store_true",
                   help="--softening: also softened along the fields' mirror images (modes.softening_mirrored)")
    p.add_argument("--both-sides", action="store_true",
                   help="--softening: hold out each one-sided shape's other side too (mouthSmile_R with mouthSmile_L)")
    p.add_argument("--learned-reference", type=int, nargs="*", metavar="P",
                   help="--real: only what the other expressions teach: p principal components of their fields "
                   "and the Laplace-Beltrami reference, for these p (0: the reference alone)")
    p.add_argument("--thickness", type=float, nargs="*",
                   help="--real: also uniform shells of these thicknesses in mm (the default's border), softened "
                   "too with --softening")
    p.add_argument("--reference", action="store_true", help="also the Laplace-Beltrami eigenfunction basis")
    p.add_argument("--flat", action="store_true", help="the control case: a flat plate of the face's outline, "
                   "uniform thickness, only the fields' components normal to it")
    args = p.parse_args()
    if args.speed:
        speed()
        return
    if args.real:
        if args.modes == 100 and "--modes" not in __import__("sys").argv:
            args.modes = 200
        if args.takes == 5 and "--takes" not in __import__("sys").argv:
            args.takes = 3
        real(args)
        return
    cfg = config.load()
    ks = [k for k in (5, 10, 20, 50, 100, 200) if k <= args.modes]
    for seed in range(1, args.actors + 1):
        v, f, names, fields, valid, about = (procedural_actor if (args.face or ("procedural" if args.flat else "ict")) == "procedural"
                                              else ict_actor)(args, seed)
        if about:
            print(about)
        n_expr = len(set(names))
        model = v * [1, 1, 0] if args.flat else v
        if args.flat:
            fields = fields * [0, 0, 1]
        started = time.perf_counter()
        thickness = cfg["thickness"]["default_mm"] if args.flat else shell_model.ShellModel.from_config(v, f, cfg).thickness
        basis = (fem.modal_basis(model, f, thickness, n_modes=args.modes) if args.flat else
                 fem.build_modal_basis(model, f, cfg, n_modes=args.modes, solver="scipy"))
        if about:
            print(f"  package default model: {args.modes} modes solved in {time.perf_counter() - started:.0f} s")
        M = basis.mass_translational
        proj = coding.project(basis.shapes, M, fields, valid)
        _, means = coding.expression_means(fields, valid, names, basis.shapes, M)
        semantic = coding.semantic_basis(means, basis.shapes, M)
        _, natural_err = coding.truncation_error(basis.shapes, M, fields, valid, ks=ks)
        _, semantic_err = coding.truncation_error(semantic, M, fields, valid, ks=ks)
        # The same, honestly: each take coded with the means of the actor's other takes.
        held_out = []
        for t in range(len(fields)):
            others = np.arange(len(fields)) != t
            _, m = coding.expression_means(fields[others], valid[others], [n for n, o in zip(names, others) if o],
                                           basis.shapes, M)
            held_out.append(coding.truncation_error(coding.semantic_basis(m, basis.shapes, M), M, fields[t], valid[t],
                                                    ks=ks)[1][0])
        held_out = np.array(held_out)
        # How much of the motion is normal to the skin, and how well the modes hold each part.
        normals = vertex_normals(model, f)
        normal = (fields * normals).sum(axis=2, keepdims=True) * normals
        share = np.median(mass_norm(M, normal) ** 2 / mass_norm(M, fields) ** 2)
        _, normal_err = coding.truncation_error(basis.shapes, M, normal, valid, ks=ks)
        _, along_err = coding.truncation_error(basis.shapes, M, fields - normal, valid, ks=ks)
        accuracy, _, _ = coding.leave_one_take_out(proj.coordinates, names)
        # The semantic route in the model-independent norm: each take coded with its actor's other takes' means,
        # within-expression variation modes and then natural modes (leave one take out).
        from facemodes.coding import model_fit

        areas = model_fit.vertex_areas(model, f)
        # 10 numbers: the means, then variation modes (2 and 5 where the expressions leave room, else all the rest).
        n_vars = [n for n in (2, 5) if n_expr + n <= 10] or [max(0, 10 - n_expr)]
        route = {n_var: model_fit.semantic_held_out(basis.shapes, M, fields, valid, areas, names, [10], n_var)[:, 0]
                 for n_var in n_vars}
        print(f"actor {seed}: {len(v) if about else args.nodes} nodes, {args.modes} modes, {len(fields)} takes; "
              f"leave-one-take-out accuracy {100 * accuracy:.0f} %; the normal part holds {100 * share:.0f} % of the "
              f"fields' squared mass norm")
        print("  semantic route, leave one take out, 10 numbers per take, area norm: " + "; ".join(
            f"{n_expr} means + {n_var} variation modes + {10 - n_expr - n_var}"
            f" natural: median {100 * np.median(e):.1f} % (max {100 * e.max():.1f})" for n_var, e in route.items()))
        if args.fit:
            fit_ks = [k for k in (20, 50, 100, 200) if k <= args.modes]
            fit = model_fit.fit_model(model, f, fields, valid, names, cfg, ks=fit_ks, n_modes=args.modes,
                                      max_evaluations=args.max_evaluations, log=print)
            print(f"  fitted: {fit.params}; leave-one-expression-out median " + ", ".join(
                f"k={k} {100 * e:.1f} %" for k, e in fit.cross_validated.items()))
            others = {"old default (1 mm, upper 3 mm, clamped)": model_fit.apply_fragment(cfg, OLD_DEFAULT),
                      "package default": cfg, model_fit.fitted_label(fit): fit.config}
            curves = model_fit.compare(model, f, fields, valid, others, ks, n_modes=args.modes, expressions=names)
            for label, e in curves.items():
                print(f"  {label:40s} median area-norm error at k = {ks}: " + " ".join(
                    f"{100 * np.median(e[:, j]):5.1f}" for j in range(len(ks))))
        if about:  # the model-independent norm the --real path reports
            area_err, _ = model_fit.errors_by_order(basis.shapes, M, fields, valid, areas, ks)
            print("  natural modes by mode order, area norm, median: " + ", ".join(
                f"k={k} {100 * np.median(area_err[:, j]):.1f} %" for j, k in enumerate(ks)))
        if args.reference:
            lb = laplace_beltrami_error(model, f, M, fields, [10, 17, 50, 100, 200])
            print("  Laplace-Beltrami reference, median relative error: " + ", ".join(
                f"{3 * k} numbers {100 * e:.1f} %" for k, e in lb))
        for j, k in enumerate(ks):
            print(f"  k = {k:3d}: relative error (median, max) natural {100 * np.median(natural_err[:, j]):5.1f} % "
                  f"({100 * natural_err[:, j].max():5.1f}); semantic {100 * np.median(semantic_err[:, j]):5.1f} % "
                  f"({100 * semantic_err[:, j].max():5.1f}), held out {100 * np.median(held_out[:, j]):5.1f} % "
                  f"({100 * held_out[:, j].max():5.1f}); natural on the normal part "
                  f"{100 * np.median(normal_err[:, j]):5.1f} %, on the part along the skin {100 * np.median(along_err[:, j]):5.1f} %")


def laplace_beltrami_error(v, f, M, fields, per_component):
    """Median relative error (mass norm) of the fields coded with k Laplace-Beltrami eigenfunctions per component."""
    import scipy.sparse.linalg as spla
    from facemodes.io.mesh import border_vertices

    n = len(v)
    L = model_fit.cotangent_laplacian(v, f)
    m = M.diagonal()[0::3]  # the lumped translational mass per node: the same norm as the modes' errors
    free = np.setdiff1d(np.arange(n), border_vertices(f))
    most = max(per_component)
    _, Q = spla.eigsh(L[free][:, free], k=most, M=sp.diags(m[free]), sigma=0)
    phi = np.zeros((n, most))
    phi[free] = Q
    weighted = m[None, :, None] * fields
    out = []
    for k in per_component:
        P = phi[:, :k]
        coded = np.einsum("nk,tkc->tnc", P, np.einsum("nk,tnc->tkc", P, weighted))
        out.append((k, float(np.median(mass_norm(M, fields - coded) / mass_norm(M, fields)))))
    return out


def mass_norm(M, fields):
    X = fields.reshape(len(fields), -1)
    return np.sqrt(np.einsum("ti,ti->t", X, (M @ X.T).T))


if __name__ == "__main__":
    main()
