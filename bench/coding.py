"""Expression coding on the phantom's true displacements, and the projection's speed.

    python bench/coding.py [--nodes 3000] [--modes 100] [--actors 2] [--takes 5]
    python bench/coding.py --speed          # 1,000 takes of a 10,000-node actor on 200 modes
    python bench/coding.py --flat           # control: the face's outline flattened, uniform 1 mm, normal parts only

Prints, per actor: the relative reconstruction error (mass norm) with k natural modes and with k semantic modes,
and the leave-one-take-out recognition accuracy. --speed times the projection alone (after loading).
"""

import argparse
import time

import numpy as np
import scipy.sparse as sp

from facemodes import coding, config, expressions, face, fem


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


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--nodes", type=int, default=3000)
    p.add_argument("--modes", type=int, default=100)
    p.add_argument("--actors", type=int, default=2)
    p.add_argument("--takes", type=int, default=5)
    p.add_argument("--speed", action="store_true")
    p.add_argument("--flat", action="store_true", help="the control case: a flat plate of the face's outline, "
                   "uniform thickness, only the fields' components normal to it")
    args = p.parse_args()
    if args.speed:
        speed()
        return
    cfg = config.load()
    ks = [k for k in (4, 10, 20, 50, 100, 200) if k <= args.modes]
    for seed in range(1, args.actors + 1):
        shape = face.actor_shape(seed)
        v, f = face.face_mesh(args.nodes, shape)
        model = v * [1, 1, 0] if args.flat else v
        thickness = cfg["thickness"]["default_mm"] if args.flat else fem.thickness_from_config(v, f, cfg["thickness"])
        basis = fem.modal_basis(model, f, thickness, n_modes=args.modes)
        names, fields = [], []
        for e in expressions.EXPRESSIONS:
            for t in range(args.takes):
                names.append(e)
                d = expressions.displacement(v, e, shape, actor_seed=seed, take=t)
                fields.append(d * [0, 0, 1] if args.flat else d)
        fields = np.array(fields)
        M = basis.mass_translational
        proj = coding.project(basis.shapes, M, fields)
        stats = coding.expression_statistics(proj.coordinates, names)
        G = coding.gram(basis.shapes, M)
        A = coding.semantic_basis(G, stats.mean)
        semantic = np.tensordot(A.T, basis.shapes, axes=(1, 0))
        _, natural_err = coding.truncation_error(basis.shapes, M, fields, ks=ks)
        _, semantic_err = coding.truncation_error(semantic, M, fields, ks=ks)
        accuracy, _, _ = coding.leave_one_take_out(proj.coordinates, names)
        print(f"actor {seed}: {args.nodes} nodes, {args.modes} modes, {len(fields)} takes; "
              f"leave-one-take-out accuracy {100 * accuracy:.0f} %")
        for k, ne, se in zip(ks, natural_err.T, semantic_err.T):
            print(f"  k = {k:3d}: relative error natural median {100 * np.median(ne):5.1f} % (max {100 * ne.max():5.1f}), "
                  f"semantic median {100 * np.median(se):5.1f} % (max {100 * se.max():5.1f})")


if __name__ == "__main__":
    main()
