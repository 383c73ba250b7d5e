"""CalculiX on the package's own model of a real face: where ccx's elements hold it, and how far they are from it.

    python bench/calculix.py [--nodes 3000] [--modes 50] [--actor 1] [--thin-mm 3]

The face: a real-face phantom actor (the vendored ICT-FaceKit face area, identity weights of seed 0), repaired to
--nodes by the repair stage, in the kit's frame. Two models: the package default (50 mm, 25 mm about the mouth,
clamped) and a uniform thin shell (--thin-mm). For each it prints how many elements ccx's expansion of S6 into a
solid folds (ccx's own *NO ANALYSIS check), then every ccx element that runs (S6 where it holds, US3 always)
against the scipy solver on the first --modes modes: frequency differences by order, the modes paired by MAC,
and how much of each scipy mode the ccx modes' span holds (mass product; the subspace measure).
"""

import argparse
import os
import tempfile
import time

import numpy as np

from facemodes import config
from facemodes.capture import ict_face
from facemodes.fem import calculix, modal_basis as fem
from facemodes.fem import shell_model
from facemodes.surface import facekit


def compare(scipy_basis, frequency, shapes, n):
    """Frequency differences by order, MAC-paired, and the subspace measure of ccx's first n modes against scipy's."""
    M = scipy_basis.mass_translational
    A = scipy_basis.shapes[:n].reshape(n, -1)
    B = shapes.reshape(len(shapes), -1)
    norm_a = np.einsum("ij,ji->i", A, M @ A.T)
    norm_b = np.einsum("ij,ji->i", B, M @ B.T)
    mac = (A @ (M @ B.T)) ** 2 / np.outer(norm_a, norm_b)
    paired = mac.max(axis=1)
    by_order = 100 * np.abs(frequency[:n] / scipy_basis.frequency_hz[:n] - 1)
    # ccx's first n shapes, M-orthonormalised: the share of each scipy mode's mass norm they hold.
    Bn = B[:n]
    L = np.linalg.cholesky(Bn @ (M @ Bn.T))
    Q = np.linalg.solve(L, Bn)
    held = ((A @ (M @ Q.T)) ** 2).sum(axis=1) / norm_a
    return by_order, paired, held


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--nodes", type=int, default=3000)
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--actor", type=int, default=1)
    p.add_argument("--thin-mm", type=float, default=3.0)
    args = p.parse_args()
    if calculix.ccx_version() is None:
        p.exit(2, "bench/calculix.py: ccx is not on PATH (Debian: apt-get install calculix-ccx)\n")
    v, f = ict_face.actor_mesh(0, args.actor)
    fixed = facekit.fe_surface(v, f, target_nodes=args.nodes, name=f"actor{args.actor}")
    v, f = fixed.vertices, fixed.faces
    print(f"real-face phantom actor {args.actor}: {len(v)} nodes, {len(f)} triangles; ccx {calculix.ccx_version()}")
    models = {"package default (50 mm, 25 mm about the mouth)": {},
              f"uniform {args.thin_mm:g} mm": {"thickness": {"default_mm": args.thin_mm, "regions": []}}}
    n = args.modes
    for name, extra in models.items():
        cfg = config.validate(extra | {"modes": {"n_modes": n, "solver": "scipy"}})
        thickness = shell_model.ShellModel.from_config(v, f, cfg).thickness
        started = time.perf_counter()
        folded = calculix.folded_elements(v, f, thickness)
        print(f"\n{name}: ccx's expansion of S6 folds {len(folded)} of {len(f)} elements "
              f"(its check: {time.perf_counter() - started:.1f} s)")
        scipy_basis = fem.build_modal_basis(v, f, cfg)
        elements = (["S6"] if not len(folded) else []) + ["US3"]
        border = scipy_basis.border
        for element in elements:
            with tempfile.TemporaryDirectory() as tmp:
                started = time.perf_counter()
                result = calculix.solve(v, f, thickness, border, boundary="clamped",
                                        material={"E": cfg["material"]["E_mpa"], "nu": cfg["material"]["nu"],
                                                  "rho": cfg["material"]["rho_t_per_mm3"]},
                                        n_modes=n + n // 5, element=element, workdir=os.path.join(tmp, "ccx"))
            wall = time.perf_counter() - started
            for upto in sorted({10, n}):
                by_order, paired, held = compare(scipy_basis, result["frequency_hz"], result["shapes"], upto)
                print(f"  ccx {element:3s} against scipy, first {upto:3d} modes: frequency difference by order median "
                      f"{np.median(by_order[:upto]):5.1f} %, max {by_order[:upto].max():5.1f} %; MAC of paired "
                      f"modes min {paired[:upto].min():.3f}; share held by ccx's first {upto}: min "
                      f"{held[:upto].min():.3f}")
            print(f"  ccx {element:3s} mode 1 at {result['frequency_hz'][0]:.0f} Hz against scipy's "
                  f"{scipy_basis.frequency_hz[0]:.0f} Hz; ccx {wall:.0f} s")


if __name__ == "__main__":
    main()
