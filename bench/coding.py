"""Expression coding on the phantom's true displacements, and the projection's speed.

    python bench/coding.py [--nodes 3000] [--modes 100] [--actors 2] [--takes 5]
    python bench/coding.py --speed          # 1,000 takes of a 10,000-node actor on 200 modes
    python bench/coding.py --flat           # control: the face's outline flattened, uniform 1 mm, normal parts only
    python bench/coding.py --reference      # also the best generic smooth basis (Laplace-Beltrami eigenfunctions)

Prints, per actor: the relative reconstruction error (mass norm) with k natural modes and with k semantic modes
(in-sample, and held out: each take coded with the means of the other takes), the error of the natural modes on
the fields' parts normal to the skin and along it, and the leave-one-take-out recognition accuracy. --reference
adds what the smoothest generic basis reaches on the same fields and in the same mass norm: the Laplace-Beltrami
eigenfunctions of the surface (cotangent Laplacian, zero on the border), k of them per component (3 k numbers);
a field these do not code compactly is one no smooth basis codes compactly. --speed times the projection alone (after loading).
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
    p.add_argument("--reference", action="store_true", help="also the Laplace-Beltrami eigenfunction basis")
    p.add_argument("--flat", action="store_true", help="the control case: a flat plate of the face's outline, "
                   "uniform thickness, only the fields' components normal to it")
    args = p.parse_args()
    if args.speed:
        speed()
        return
    cfg = config.load()
    ks = [k for k in (5, 10, 20, 50, 100, 200) if k <= args.modes]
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
        _, means = coding.expression_means(fields, None, names, basis.shapes, M)
        semantic = coding.semantic_basis(means, basis.shapes, M)
        _, natural_err = coding.truncation_error(basis.shapes, M, fields, ks=ks)
        _, semantic_err = coding.truncation_error(semantic, M, fields, ks=ks)
        # The same, honestly: each take coded with the means of the actor's other takes.
        held_out = []
        for t in range(len(fields)):
            others = np.arange(len(fields)) != t
            _, m = coding.expression_means(fields[others], None, [n for n, o in zip(names, others) if o],
                                           basis.shapes, M)
            held_out.append(coding.truncation_error(coding.semantic_basis(m, basis.shapes, M), M, fields[t], ks=ks)[1][0])
        held_out = np.array(held_out)
        # How much of the motion is normal to the skin, and how well the modes hold each part.
        normals = mesh_normals(model, f)
        normal = (fields * normals).sum(axis=2, keepdims=True) * normals
        share = np.median(mass_norm(M, normal) ** 2 / mass_norm(M, fields) ** 2)
        _, normal_err = coding.truncation_error(basis.shapes, M, normal, ks=ks)
        _, along_err = coding.truncation_error(basis.shapes, M, fields - normal, ks=ks)
        accuracy, _, _ = coding.leave_one_take_out(proj.coordinates, names)
        print(f"actor {seed}: {args.nodes} nodes, {args.modes} modes, {len(fields)} takes; "
              f"leave-one-take-out accuracy {100 * accuracy:.0f} %; the normal part holds {100 * share:.0f} % of the "
              f"fields' squared mass norm")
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
    from facemodes.mesh import border_vertices

    n = len(v)
    rows, cols, vals = [], [], []
    for k in range(3):  # cotangent weights: the P1 stiffness of the surface Laplacian
        i, j, o = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
        a, b = v[i] - v[o], v[j] - v[o]
        w = 0.5 * np.einsum("ij,ij->i", a, b) / np.linalg.norm(np.cross(a, b), axis=1)
        rows += [i, j, i, j]
        cols += [j, i, i, j]
        vals += [-w, -w, w, w]
    L = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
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


def mesh_normals(v, f):
    """Unit vertex normals, area-weighted."""
    n = np.zeros_like(v)
    face_normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for i in range(3):
        np.add.at(n, f[:, i], face_normals)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def mass_norm(M, fields):
    X = fields.reshape(len(fields), -1)
    return np.sqrt(np.einsum("ti,ti->t", X, (M @ X.T).T))


if __name__ == "__main__":
    main()
