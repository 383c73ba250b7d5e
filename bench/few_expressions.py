"""An actor who gave few whole expressions: what fit-model's basis trial chooses, against the generic basis.

    python bench/few_expressions.py [--nodes 3000] [--takes 3] [--ks 10 20 50 100 200] [--search]
    python bench/few_expressions.py --learning-curve [--sizes 1 2 4 8 16 32 64] [--repeats 3] [--softenings 0.995]
                                    [--both-sides]

The eight-combination case (default): the ICT-FaceKit's (../shared/data) eight FACS-style combinations of its
shapes (surface.facekit.COMBINATIONS: smile, sad, surprise, anger, disgust, pucker, cheek puff, stretch), --takes
takes each (shape weights varied by 10 %), on an FE surface of the kit's neutral made by the repair stage (--nodes).
Each expression is held out with all its takes; on the other seven's takes fit-model's basis trial
(model_fit.fit_softening: the shell unsoftened and softened at each of --softenings, default fit-model's
model_fit.SOFTENINGS, with and without mirror images, and the generic basis alone and after model_fit.LEARNED
directions, each judged with the seven's expressions held out in turn) chooses the basis, which is then built from the seven's takes and codes the held-out
expression's takes. The shell is the package's default model (50 mm, 25 mm about the mouth); --search runs
fit-model's whole search for it first (--boundaries, --max-evaluations), as `facemodes fit-model` does. Prints per
held-out expression what was chosen and its error, and the generic basis' (Laplace-Beltrami eigenfunctions, zero
on the border, as many numbers); then the medians over the eight and whether the chosen basis is at or below the
generic basis at every k. Relative error in the area norm (the same for every basis), at k numbers.

--learning-curve: how many expressions to capture. The kit's 77 fields (the eight combinations' takes and the 53
single shapes); each combination held out in turn, the actor's captured expressions drawn (--repeats times,
seeded) among those sharing no kit shape with it, n of them for each n of --sizes; the basis trial on them chooses
the basis, which codes the held-out combination. Prints, per n, the medians (over held-out combinations and draws)
of the chosen basis and of the generic basis at each k, and how often each kind of basis was chosen.
"""

import argparse
import collections
import time
from pathlib import Path

import numpy as np

from facemodes import config
from facemodes.coding import model_fit
from facemodes.fem import modal_basis as fem
from facemodes.surface import facekit

KIT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" / "face.npz"


def code_with_choice(v, f, fields, valid, expressions, train, test, base, ks, args, unseen=None):
    """The basis trial on the takes `train` (mask), then the chosen basis built from them codes the takes `test`:
    (the trial's report, errors (test takes, len(ks)), the generic basis' errors on the same takes)."""
    names = [e for e, t in zip(expressions, train) if t]
    cfg = base
    if args.search:
        fit = model_fit.fit_model(v, f, fields[train], valid[train], names, base, ks=ks, n_modes=max(ks),
                                  boundaries=args.boundaries.split(","), max_evaluations=args.max_evaluations,
                                  map_exponents=(), softenings=args.softenings)
        chosen, trial = fit.config, fit.softening
    else:
        chosen, trial = model_fit.fit_softening(v, f, fields[train], valid[train], names, cfg, ks, max(ks),
                                                args.softenings,
                                                unseen=None if unseen is None else (lambda e: unseen(names, e)))
    still = np.where(valid[train][..., None], fields[train], 0.0)
    basis = fem.build_modal_basis(v, f, chosen, n_modes=max(ks), solver="scipy",
                                  deformations=still if fem.needs_takes(chosen) else None)
    areas = model_fit.vertex_areas(v, f)
    errors = model_fit.errors_by_order(basis.shapes, basis.mass_translational, fields[test], valid[test], areas,
                                       ks)[0]
    S, M = model_fit.laplace_beltrami_basis(v, f, max(ks), "dirichlet")
    reference = model_fit.errors_by_order(S, M, fields[test], valid[test], areas, ks)[0]
    return trial, errors, reference


def fmt(values):
    return " / ".join(f"{100 * x:.1f}" for x in values)


def eight(args, kit, base):
    expressions = kit.expressions
    names = list(dict.fromkeys(expressions))
    labels = np.array(expressions)
    fields, valid = kit.displacement, kit.valid
    rows = []
    for e in names:
        started = time.perf_counter()
        trial, errors, reference = code_with_choice(kit.vertices, kit.faces, fields, valid, expressions,
                                                    labels != e, labels == e, base, args.ks, args)
        rows.append((e, trial["chosen"], errors.mean(axis=0), reference.mean(axis=0)))
        print(f"{e:>10} held out: chosen {trial['chosen']!r} ({time.perf_counter() - started:.0f} s); error at k = "
              f"{' / '.join(map(str, args.ks))}: {fmt(errors.mean(axis=0))} % (generic basis "
              f"{fmt(reference.mean(axis=0))} %); the trial's own estimate {fmt(trial['held_out'].values())} %"
              + (f", at or below the generic basis on {'/'.join(map(str, trial['wins'][trial['chosen']].values()))}"
                 f" of {trial['expressions']} (sign test: {trial['wins_needed']})"
                 if trial.get("wins", {}).get(trial["chosen"]) else ""), flush=True)
    chosen = np.median([r[2] for r in rows], axis=0)
    generic = np.median([r[3] for r in rows], axis=0)
    print(f"median of the {len(rows)} held-out expressions at k = {' / '.join(map(str, args.ks))}: chosen "
          f"{fmt(chosen)} %, generic basis {fmt(generic)} %; at or below it at every k: "
          f"{bool(np.all(chosen <= generic + 1e-12))}; chosen: "
          + ", ".join(f"{label} {n}" for label, n in collections.Counter(r[1] for r in rows).most_common()))


def learning_curve(args, kit, base):
    expressions = kit.expressions
    labels = np.array(expressions)
    held_out = list(facekit.COMBINATIONS)
    rng = np.random.default_rng(0)
    for n in args.sizes:
        chosen, generic, kinds = [], [], collections.Counter()
        started = time.perf_counter()
        for e in held_out:
            pool = sorted({x for x, ok in zip(expressions, facekit.unseen_by(expressions, e)) if ok})
            if n > len(pool):
                continue
            for _ in range(args.repeats if n < len(pool) else 1):
                picked = set(rng.choice(pool, n, replace=False)) if n < len(pool) else set(pool)
                train = np.isin(labels, list(picked))
                trial, errors, reference = code_with_choice(
                    kit.vertices, kit.faces, kit.displacement, kit.valid, expressions, train, labels == e, base,
                    args.ks, args, unseen=lambda names, held: facekit.unseen_by(names, held,
                                                                               both_sides=args.both_sides))
                chosen.append(errors.mean(axis=0))
                generic.append(reference.mean(axis=0))
                kinds[trial.get("chosen", "generic (one expression: no trial)")] += 1
        if not chosen:
            continue
        print(f"{n:3d} expressions captured ({len(chosen)} held-out cases, {time.perf_counter() - started:.0f} s): "
              f"chosen {fmt(np.median(chosen, axis=0))} %, generic basis {fmt(np.median(generic, axis=0))} % at "
              f"k = {' / '.join(map(str, args.ks))}; chosen: "
              + ", ".join(f"{label} {c}" for label, c in kinds.most_common()), flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--nodes", type=int, default=3000)
    p.add_argument("--takes", type=int, default=3)
    p.add_argument("--ks", type=int, nargs="+", default=[10, 20, 50, 100, 200])
    p.add_argument("--search", action="store_true", help="fit-model's whole search for the shell first")
    p.add_argument("--boundaries", default="clamped,mixed,free")
    p.add_argument("--max-evaluations", type=int, default=24)
    p.add_argument("--softenings", type=float, nargs="*", default=list(model_fit.SOFTENINGS),
                   help="the trial's softenings of the shell (default fit-model's, model_fit.SOFTENINGS)")
    p.add_argument("--learning-curve", action="store_true")
    p.add_argument("--both-sides", action="store_true", help="--learning-curve: the trial holds out the other side "
                   "of each one-sided shape with it (as the new combination has no counterpart among the takes)")
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64])
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    if not KIT.is_file():
        raise SystemExit(f"{KIT}: the ICT-FaceKit data is absent (../shared/data beside the repository)")
    kit = facekit.fe_fields(KIT, args.nodes, takes=args.takes, singles=args.learning_curve)
    base = config.validate({})
    print(f"{len(kit.vertices)} nodes, {len(kit.takes)} takes of {len(set(kit.expressions))} expressions; "
          f"the shell: {base['thickness']['default_mm']:g} mm (the package default)"
          + (", searched by fit-model" if args.search else ""), flush=True)
    (learning_curve if args.learning_curve else eight)(args, kit, base)


if __name__ == "__main__":
    main()
