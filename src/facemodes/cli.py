"""The `facemodes` command: one subcommand per pipeline stage, thin over the package."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def cmd_face(args) -> None:
    from . import face
    from .mesh import write_surface

    shape = face.actor_shape(args.seed) if args.seed is not None else face.FaceShape()
    vertices, faces = face.face_mesh(args.nodes, shape)
    write_surface(args.out, vertices, faces)
    _log(f"wrote {args.out}: {len(vertices)} nodes, {len(faces)} triangles")


def cmd_phantom(args) -> None:
    from . import config as cfg
    from . import camera_effects, phantom

    config = cfg.load(args.config)
    p = config["phantom"]
    size = p["image_size"]
    if args.size:
        try:
            size = [int(v) for v in args.size.lower().split("x")]
        except ValueError:
            size = []
        if len(size) != 2 or min(size) < 64:
            raise ValueError(f"--size must be WIDTHxHEIGHT of at least 64 px, e.g. 1280x1024, not {args.size!r}")
    actors = args.actors if args.actors is not None else config["face"]["actors"]
    phantom.write_dataset(args.out, seed=p["seed"] if args.seed is None else args.seed, actors=actors,
                          takes=p["takes"] if args.takes is None else args.takes, image_size=tuple(size),
                          noise=p["noise"] if args.noise is None else args.noise, n_boards=p["boards"],
                          expression_names=p["expressions"], variation=p["variation"],
                          head_motion_deg=p["head_motion_deg"], head_motion_mm=p["head_motion_mm"],
                          camera=camera_effects.from_config(p, args.camera, vignetting=args.vignetting,
                                                            gamma=args.gamma, contrast=args.contrast,
                                                            lens_blur_px=args.lens_blur, jpeg_quality=args.jpeg),
                          log=_log)
    _log(f"wrote the phantom capture session to {args.out}")


def cmd_calibrate(args) -> None:
    from . import calibrate

    folder = Path(args.folder)
    board = calibrate.parse_board(args.board) if args.board else calibrate.read_board_json(folder / "board.json")
    rig = calibrate.calibrate(folder, board, backend=args.backend, log=_log)
    calibrate.write_rig(args.out, rig)
    used = sum(v["used"] for v in rig["views"])
    _log(f"wrote {args.out}: {used} of {len(rig['views'])} views, RMS {rig['rms_px']:.3f} px, "
         f"epipolar RMS {rig['epipolar_rms_px']:.3f} px ({rig['backend']})")
    if "mrcal" in rig:
        m = rig["mrcal"]
        u = m["projection_uncertainty"]
        _log(f"mrcal: {m['n_outliers']} of {m['n_corners']} corners rejected as outliers; projection uncertainty "
             f"at the image centre {u['left']['at_distance_px']:.3f} px (left), {u['right']['at_distance_px']:.3f} "
             f"px (right) at the boards' distance; models {calibrate.cameramodel_path(args.out, 'left')}, "
             f"{calibrate.cameramodel_path(args.out, 'right')}")


def cmd_reconstruct(args) -> None:
    from . import config as cfg
    from . import reconstruct

    m = cfg.load(args.config)["measure"]
    rec = reconstruct.measure_neutral(args.rig, args.left, args.right, args.out, step=m["step_px"],
                                      radius=m["subset_radius_px"], zncc_min=m["zncc_min"], colmap=not args.no_colmap,
                                      near_mm=m["near_mm"], far_mm=m["far_mm"], min_coverage=m["min_coverage"],
                                      log=_log)
    _log(f"wrote {args.out}/neutral.ply and neutral.h5: {rec.valid.sum()} of {len(rec.valid)} grid points measured")


def cmd_track(args) -> None:
    import numpy as np

    from . import config as cfg
    from . import track

    m = cfg.load(args.config)["measure"]
    take = Path(args.take)
    result = track.measure_take(args.rig, args.neutral, take / "left.png", take / "right.png", args.out,
                                radius=m["subset_radius_px"], zncc_min=m["zncc_min"], log=_log)
    _log(f"wrote {args.out}: {result.valid.sum()} of {(~np.isnan(result.vertices[:, 0])).sum()} measured neutral "
         f"points tracked")


def cmd_repair(args) -> None:
    from . import config as cfg
    from . import repair

    r = cfg.load(args.config)["repair"]
    repaired = repair.repair_file(args.neutral, args.out, target_nodes=args.target_nodes or r["target_nodes"],
                                  max_hole_fraction=r["max_hole_fraction"], crop_radius_mm=r["crop_radius_mm"],
                                  log=_log)
    rep = repaired.report
    _log(f"wrote {args.out}: {rep.nodes} nodes, {len(rep.holes_filled)} holes filled, min angle "
         f"{rep.min_angle_deg:.1f} deg; report beside it")


def cmd_transfer(args) -> None:
    from . import config as cfg
    from . import repair

    r = cfg.load(args.config)["repair"]
    fraction = repair.transfer_file(args.surface, args.neutral, args.take_file, args.out, args.name,
                                    max_distance_mm=r["max_distance_mm"])
    _log(f"wrote {args.out}: {100 * fraction:.0f} % of the FE nodes measured")


def cmd_modes(args) -> None:
    from . import config as cfg
    from .fem import build_modal_basis
    from .mesh import read_surface
    from .modes_file import write_modes, write_vtu

    config = cfg.load(args.config)
    vertices, faces = read_surface(args.mesh)
    if config["modes"]["boundary"] != "free":
        from .mesh import check_surface

        check_surface(vertices, faces, name=str(args.mesh), need_border=True)
    basis = build_modal_basis(vertices, faces, config, n_modes=args.n_modes, solver=args.solver, log=_log)
    write_modes(args.out, basis, {"config_sha256": cfg.checksum(config), "mesh_file": str(args.mesh)})
    if args.vtu:
        write_vtu(args.vtu, basis)
    f = basis.frequency_hz
    _log(f"wrote {args.out}: {basis.n_modes} modes, {f[0]:.1f} to {f[-1]:.1f} Hz, "
         f"{basis.provenance['wall_time_s']:.1f} s ({basis.provenance['solver']})")


def cmd_deck(args) -> None:
    from . import config as cfg
    from .fem import write_calculix_deck
    from .mesh import read_surface

    vertices, faces = read_surface(args.mesh)
    info = write_calculix_deck(args.out, vertices, faces, cfg.load(args.config), args.n_modes)
    _log(f"wrote {args.out}: {info['n_nodes']} nodes, {info['n_elements']} {info['element']} elements")


def cmd_plot_modes(args) -> None:
    from . import report
    from .modes_file import read_modes

    basis = read_modes(args.modes)
    if args.shapes:
        report.plot_mode_shapes(basis, args.shapes, n=args.n)
    if args.frequencies:
        report.plot_frequencies(basis, args.frequencies)


def cmd_project(args) -> None:
    from . import coding
    from . import config as cfg
    from .displacements import read_displacements
    from .modes_file import read_modes

    config = cfg.load(args.config)
    basis = read_modes(args.modes)
    d = read_displacements(args.displacements, n_vertices=len(basis.vertices))
    tikhonov = config["coding"]["tikhonov"] if args.tikhonov is None else args.tikhonov
    p = coding.project(basis.shapes, basis.mass_translational, d.displacement, d.valid, tikhonov=tikhonov,
                       method=args.method or config["coding"]["method"])
    coding.write_coordinates(args.out, p, d.takes, basis.frequency_hz,
                             {"modes_mesh_sha256": basis.provenance["mesh_sha256"]})
    for take, r, v, c in zip(d.takes, p.residual, p.valid_fraction, p.condition):
        _log(f"{take}: residual {100 * r:.1f} %, valid {100 * v:.0f} %, condition {c:.3g}")


def cmd_synthesize(args) -> None:
    from . import coding
    from .mesh import write_surface
    from .modes_file import read_modes

    basis = read_modes(args.modes)
    p, takes = coding.read_coordinates(args.coordinates)
    if args.take not in takes:
        raise ValueError(f"{args.coordinates}: no take {args.take!r} (has {', '.join(takes)})")
    c = p.coordinates[takes.index(args.take)]
    k = args.n_modes or len(c)
    displacement = coding.synthesize(basis.shapes[:k], c[:k])
    write_surface(args.out, basis.vertices + args.scale * displacement, basis.faces,
                  point_data={"displacement": displacement})
    _log(f"wrote {args.out}: {args.take} from {k} coordinates")


def cmd_info(args) -> None:
    from .modes_file import read_modes

    basis = read_modes(args.modes)
    print(f"{args.modes}: {len(basis.vertices)} nodes, {len(basis.faces)} triangles, {basis.n_modes} modes")
    print("frequencies (Hz): " + " ".join(f"{f:.1f}" for f in basis.frequency_hz[:10]) + (" ..." if basis.n_modes > 10 else ""))
    for key, value in sorted(basis.provenance.items()):
        print(f"  {key}: {value}")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="facemodes", description=__doc__)
    p.add_argument("--version", action="version", version=f"facemodes {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("face", help="write the embedded procedural face surface (PLY, mm)")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--nodes", type=int, default=3000)
    s.add_argument("--seed", type=int, default=None, help="actor seed (omitted: the average face)")
    s.set_defaults(run=cmd_face)

    s = sub.add_parser("phantom", help="a phantom capture session with its ground truth (images, truth.h5)")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--actors", type=int, default=None, help="how many actors (default: the config's face.actors)")
    s.add_argument("--takes", type=int, default=None)
    s.add_argument("--size", default=None, help="WIDTHxHEIGHT in px (default 1280x1024)")
    s.add_argument("--noise", type=float, default=None, help="sensor noise, grey levels")
    s.add_argument("--camera", choices=["realistic"], default=None,
                   help="camera options preset: realistic = vignetting 0.3, gamma 2.2, contrast 0.7, lens blur "
                        "0.7 px, 3 more grey levels of noise, JPEG 85; the flags below override it")
    s.add_argument("--vignetting", type=float, default=None, help="brightness lost at the corners (0-0.9)")
    s.add_argument("--gamma", type=float, default=None, help="tone curve exponent (1 = linear)")
    s.add_argument("--contrast", type=float, default=None, help="contrast factor (0-1; 1 = unchanged)")
    s.add_argument("--lens-blur", type=float, default=None, help="lens blur, Gaussian sigma px")
    s.add_argument("--jpeg", type=int, default=None, help="JPEG quality 1-100 (default: lossless)")
    s.add_argument("--config", type=Path, default=None)
    s.set_defaults(run=cmd_phantom)

    s = sub.add_parser("calibrate", help="calibrate the stereo rig from board images (rig file, JSON)")
    s.add_argument("folder", type=Path, help="DATASET/calibration, with left/ and right/ images paired by name")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--board", default=None, help="e.g. charuco:9x7:20:15:DICT_5X5_100 or chessboard:9x6:25 "
                   "(default: FOLDER/board.json)")
    s.add_argument("--backend", choices=["opencv", "mrcal", "auto"], default="opencv",
                   help="opencv (default), mrcal (mrcal-calibrate-cameras, LENSMODEL_OPENCV8; its .cameramodel "
                   "files go beside --out) or auto (mrcal when installed, else opencv)")
    s.set_defaults(run=cmd_calibrate)

    s = sub.add_parser("reconstruct", help="the measured neutral face from a stereo pair (mesh, grid, mm)")
    s.add_argument("rig", type=Path, help="rig file (facemodes calibrate)")
    s.add_argument("left", type=Path)
    s.add_argument("right", type=Path)
    s.add_argument("--out", required=True, type=Path, help="folder for neutral.ply, neutral.h5, left.png, colmap/")
    s.add_argument("--no-colmap", action="store_true", help="skip the COLMAP workspace")
    s.add_argument("--config", type=Path, default=None, help="YAML configuration (its measure section)")
    s.set_defaults(run=cmd_reconstruct)

    s = sub.add_parser("track", help="one take's displacement at every measured neutral point (HDF5)")
    s.add_argument("rig", type=Path)
    s.add_argument("neutral", type=Path, help="the folder facemodes reconstruct wrote")
    s.add_argument("take", type=Path, help="the take's folder, with left.png and right.png")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--config", type=Path, default=None)
    s.set_defaults(run=cmd_track)

    s = sub.add_parser("repair", help="the FE surface from the measured neutral (pymeshlab; PLY and a report)")
    s.add_argument("neutral", type=Path, help="the measured neutral mesh (neutral.ply)")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--target-nodes", type=int, default=None)
    s.add_argument("--config", type=Path, default=None, help="YAML configuration (its repair section)")
    s.set_defaults(run=cmd_repair)

    s = sub.add_parser("transfer", help="a tracked take's displacement on the FE surface's nodes (HDF5)")
    s.add_argument("surface", type=Path, help="the FE surface (facemodes repair)")
    s.add_argument("neutral", type=Path, help="the measured neutral mesh the take was tracked from")
    s.add_argument("take_file", type=Path, help="the take file (facemodes track)")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--name", required=True, help="the take's name, e.g. smile/take1")
    s.add_argument("--config", type=Path, default=None)
    s.set_defaults(run=cmd_transfer)

    s = sub.add_parser("modes", help="the natural modal basis of a surface (HDF5)")
    s.add_argument("mesh", type=Path, help="triangle surface meshio reads (PLY, OBJ, STL, VTU...), mm")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--n-modes", type=int, default=None)
    s.add_argument("--solver", choices=["scipy", "calculix", "auto"], default=None)
    s.add_argument("--config", type=Path, default=None)
    s.add_argument("--vtu", type=Path, default=None, help="also write the modes as VTU point data")
    s.set_defaults(run=cmd_modes)

    s = sub.add_parser("deck", help="write the shell model as a CalculiX input deck")
    s.add_argument("mesh", type=Path)
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--n-modes", type=int, default=None)
    s.add_argument("--config", type=Path, default=None)
    s.set_defaults(run=cmd_deck)

    s = sub.add_parser("plot-modes", help="pictures of a modes file")
    s.add_argument("modes", type=Path)
    s.add_argument("--shapes", type=Path, help="PNG of the first mode shapes")
    s.add_argument("--frequencies", type=Path, help="PNG of frequency against mode number")
    s.add_argument("-n", type=int, default=6)
    s.set_defaults(run=cmd_plot_modes)

    s = sub.add_parser("project", help="coordinates of every take in a modal basis")
    s.add_argument("modes", type=Path)
    s.add_argument("displacements", type=Path, help="displacements file (HDF5) or one take as VTU point data")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--tikhonov", type=float, default=None)
    s.add_argument("--method", choices=["least-squares", "inner"], default=None)
    s.add_argument("--config", type=Path, default=None)
    s.set_defaults(run=cmd_project)

    s = sub.add_parser("synthesize", help="a take's expression surface rebuilt from its coordinates (PLY, mm)")
    s.add_argument("modes", type=Path)
    s.add_argument("coordinates", type=Path)
    s.add_argument("--take", required=True)
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--n-modes", type=int, default=None, help="keep the first N coordinates only")
    s.add_argument("--scale", type=float, default=1.0, help="exaggerate the displacement")
    s.set_defaults(run=cmd_synthesize)

    s = sub.add_parser("info", help="summary and provenance of a modes file")
    s.add_argument("modes", type=Path)
    s.set_defaults(run=cmd_info)
    return p


def main(argv=None) -> int:
    from .calculix import CalculixError
    from .calibrate import CalibrationError
    from .config import ConfigError
    from .mesh import MeshError
    from .displacements import DisplacementsFileError
    from .modes_file import ModesFileError

    args = parser().parse_args(argv)
    try:
        args.run(args)
    except (MeshError, ConfigError, ModesFileError, DisplacementsFileError, CalculixError, CalibrationError, ValueError,
            OSError) as exc:
        print(f"facemodes {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
