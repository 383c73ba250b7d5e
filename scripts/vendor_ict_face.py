"""Regenerate the vendored real face (src/facemodes/data/ict_face.npz) from the ICT-FaceKit face area.

    python scripts/vendor_ict_face.py [--kit ../shared/data/ict-facekit] [--identity-modes 30]

Not a workflow script: run by hand when the vendored arrays change. Keeps the kit's narrow face area (its vertices
0..6705 and quads 0..6559: forehead to chin, ear to ear at the cheeks, with the openings at the eyes and the mouth;
the wider area adds neck, ears and the back of the jaw, which a frontal rig does not frame), the first
--identity-modes identity modes and all 53 expression shapes, in mm. Shapes are quantised to int16 with one scale
per array (the step is printed), the neutral and the UVs stay float32; np.savez_compressed.
"""

import argparse
import shutil
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def quantise(a: np.ndarray) -> tuple[np.ndarray, float]:
    scale = float(np.abs(a).max()) / 32000.0
    return np.rint(a / scale).astype(np.int16), scale


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kit", type=Path, default=REPO.parent / "shared" / "data" / "ict-facekit")
    p.add_argument("--identity-modes", type=int, default=30)
    p.add_argument("--out", type=Path, default=REPO / "src" / "facemodes" / "data" / "ict_face.npz")
    args = p.parse_args()
    kit = np.load(args.kit / "face.npz")
    nv, nq = int(kit["narrow_vertices"]), int(kit["narrow_polygons"])
    quads = kit["polygons_quads"][:nq]
    assert quads.max() < nv, "the narrow quads use only the narrow vertices"
    identity, identity_scale = quantise(10.0 * kit["identity_deltas"][: args.identity_modes, :nv])
    expression, expression_scale = quantise(10.0 * kit["expression_deltas"][:, :nv])
    arrays = dict(neutral_mm=(10.0 * kit["neutral"][:nv]).astype(np.float32), quads=quads.astype(np.uint16),
                  uv=kit["uv"][:nv].astype(np.float32),
                  identity_names=kit["identity_names"][: args.identity_modes], identity_int16=identity,
                  identity_scale_mm=np.float64(identity_scale),
                  expression_names=kit["expression_names"], expression_int16=expression,
                  expression_scale_mm=np.float64(expression_scale),
                  source=np.array("ICT-FaceKit da5f95a FaceXModel, narrow face area, mm"))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    shutil.copyfile(args.kit / "LICENSE", args.out.parent / "LICENSE")
    print(f"wrote {args.out}: {nv} vertices, {nq} quads, {args.identity_modes} identity modes (step "
          f"{identity_scale * 1e3:.2f} um), {len(expression)} expression shapes (step {expression_scale * 1e3:.2f} um),"
          f" {args.out.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
