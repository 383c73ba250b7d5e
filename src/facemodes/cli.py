"""The `facemodes` command: one subcommand per pipeline stage, thin over the package."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from . import __version__


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def cmd_face(args) -> None:
    from .capture import face
    from .io.mesh import write_surface

    shape = face.actor_shape(args.seed) if args.seed is not None else face.FaceShape()
    vertices, faces = face.face_mesh(args.nodes, shape)
    write_surface(args.out, vertices, faces)
    _log(f"wrote {args.out}: {len(vertices)} nodes, {len(faces)} triangles")


def cmd_phantom(args) -> None:
    from . import config as cfg
    from .capture import camera_effects, phantom

    config = args.settings
    actors = args.actors if args.actors is not None else config["face"]["actors"]
    # A camera option's flag given over the preset wins even at its default (--vignetting 0: off).
    given = {key for dest, _, key, _ in args.settings_table if dest in args.given}
    camera = camera_effects.from_config(config["phantom"], **{
        key: config["phantom"][key] for key in camera_effects.OPTIONS if f"phantom.{key}" in given})
    phantom.write_dataset(args.out, actors=actors, log=_log, **cfg.arguments(config, "write_dataset"), camera=camera)
    _log(f"wrote the phantom capture session to {args.out}")


def cmd_calibrate(args) -> None:
    from .io.rig import cameramodel_path
    from .measure import calibrate

    rig = calibrate.calibrate_folder(args.folder, args.out, backend=args.backend, board=args.board, log=_log)
    used = sum(v["used"] for v in rig.views)
    _log(f"wrote {args.out}: {used} of {len(rig.views)} views, RMS {rig.rms_px:.3f} px, "
         f"epipolar RMS {rig.epipolar_rms_px:.3f} px ({rig.backend})")
    if rig.mrcal is not None:
        m = rig.mrcal
        u = m["projection_uncertainty"]
        _log(f"mrcal: {m['n_outliers']} of {m['n_corners']} corners rejected as outliers; projection uncertainty "
             f"at the image centre {u['left']['at_distance_px']:.3f} px (left), {u['right']['at_distance_px']:.3f} "
             f"px (right) at the boards' distance; models {cameramodel_path(args.out, 'left')}, "
             f"{cameramodel_path(args.out, 'right')}")


def cmd_reconstruct(args) -> None:
    from . import config as cfg
    from .io.provenance import provenance
    from .measure import reconstruct

    rec = reconstruct.measure_neutral(args.rig, args.left, args.right, args.out, colmap=not args.no_colmap, log=_log,
                                      attrs=provenance(args.settings),
                                      **cfg.arguments(args.settings, "measure_neutral"))
    _log(f"wrote {args.out}/neutral.ply and neutral.h5: {rec.valid.sum()} of {len(rec.valid)} grid points measured")


def cmd_track_sequence(args) -> None:
    from . import config as cfg
    from .io.provenance import provenance
    from .measure import track

    n = track.measure_sequence(args.rig, args.neutral, args.sequence, args.out, args.fps, log=_log,
                               attrs=provenance(args.settings), **cfg.arguments(args.settings, "measure_sequence"))
    _log(f"wrote {args.out}: {n} frames")


def cmd_track(args) -> None:
    import numpy as np

    from . import config as cfg
    from .io.provenance import provenance
    from .io import images
    from .measure import track

    left, right = images.view_images(args.take)
    result = track.measure_take(args.rig, args.neutral, left, right, args.out, log=_log,
                                attrs=provenance(args.settings), **cfg.arguments(args.settings, "measure_take"))
    _log(f"wrote {args.out}: {result.valid.sum()} of {(~np.isnan(result.vertices[:, 0])).sum()} measured neutral "
         f"points tracked")


def cmd_repair(args) -> None:
    from . import config as cfg
    from .surface import repair

    repaired = repair.repair_file(args.neutral, args.out, log=_log, **cfg.arguments(args.settings, "repair_file"))
    rep = repaired.report
    _log(f"wrote {args.out}: {rep.nodes} nodes, {len(rep.holes_filled)} holes filled, min angle "
         f"{rep.min_angle_deg:.1f} deg; report beside it")


def cmd_transfer(args) -> None:
    from . import config as cfg
    from .io.provenance import provenance
    from .surface import repair

    fraction = repair.transfer_file(args.surface, args.neutral, args.take_file, args.out, args.name,
                                    attrs=provenance(args.settings), **cfg.arguments(args.settings, "transfer_file"))
    _log(f"wrote {args.out}: {100 * fraction:.0f} % of the FE nodes measured")


def cmd_template(args) -> None:
    from .surface import registration

    t = registration.template_file(args.out, args.nodes, args.source)
    _log(f"wrote {args.out}: {'the default template' if args.source is None else args.source} remeshed, "
         f"{len(t.vertices)} nodes; report and VTU beside it")


def cmd_register(args) -> None:
    from . import config as cfg
    from .io.correspondence import surface_path
    from .io.provenance import provenance
    from .surface import registration

    reg = registration.register_file(args.template, args.surface, args.out, attrs=provenance(args.settings),
                                     log=_log, **cfg.arguments(args.settings, "register_file"))
    if args.figure:
        from .report import figures

        figures.plot_registration(reg, args.figure)
    ok = reg.valid
    _log(f"wrote {args.out} and {surface_path(args.out)}: {100 * ok.mean():.0f} % of the template's nodes on the "
         f"measured face, median distance {reg.report['median_distance_mm']:.3f} mm")


def cmd_carry(args) -> None:
    from .io.provenance import provenance
    from .surface import population

    share = population.carry_file(args.correspondence, args.surface, args.displacements, args.out, args.actor,
                                  attrs=provenance(args.settings))
    _log(f"wrote {args.out}: {100 * share:.0f} % of the template's nodes measured over the takes")


def cmd_population_face(args) -> None:
    from .io.provenance import provenance
    from .surface import population

    face = population.population_face_file(args.template, args.correspondences, args.out,
                                           attrs=provenance(args.settings))
    _log(f"wrote {args.out}: the mean of {len(args.correspondences)} registered actors, {len(face)} nodes")


def cmd_population_takes(args) -> None:
    from .io.provenance import provenance
    from .surface import population

    takes = population.population_takes_file(args.template, args.face, args.takes, args.out,
                                             attrs=provenance(args.settings))
    _log(f"wrote {args.out}: {len(takes.takes)} takes of {len({t.split('/')[0] for t in takes.takes})} actors")


def cmd_recognize_population(args) -> None:
    from .coding import population

    accuracy, _, _, per_actor, spread = population.population_recognition_file(args.coordinates, args.out,
                                                                             args.spread)
    _log(f"wrote {args.out} and {args.spread}: leave-one-actor-out accuracy {100 * accuracy:.1f} % (" + ", ".join(
        f"{a} {100 * v:.0f} %" for a, v in per_actor.items()) + ")")


def cmd_transfer_expression(args) -> None:
    from .report import transfer

    if (args.rig is None) != (args.left is None) or (args.left is None) != (args.right is None):
        raise ValueError("--rig, --left and --right go together (the texture: the target's neutral pair)")
    _, covered = transfer.transfer_files(args.modes, args.coordinates, args.expression, args.correspondence,
                                         args.surface, args.out, args.rig, args.left, args.right, args.takes,
                                         log=_log)
    _log(f"wrote {args.out}: {args.expression} on {args.surface} ({100 * covered:.0f} % of its nodes under the "
         f"measured template)")


def cmd_modes(args) -> None:
    from .fem.modal_basis import modes_file

    basis = modes_file(args.mesh, args.out, args.settings, args.displacements, vtu=args.vtu, log=_log)
    f = basis.frequency_hz
    _log(f"wrote {args.out}: {basis.n_modes} modes, {f.min():.3g} to {f.max():.3g} Hz, "
         f"{basis.provenance['wall_time_s']:.1f} s ({basis.provenance['solver']})")


def cmd_fit_model(args) -> None:
    from . import config as cfg
    from .coding import model_fit

    model_fit.fit_model_file(args.mesh, args.displacements, args.out, args.settings,
                             **cfg.arguments(args.settings, "fit_model_file"), figure=args.figure, log=_log)


def cmd_deck(args) -> None:
    from .fem.modal_basis import deck_file

    info = deck_file(args.mesh, args.out, args.settings)
    _log(f"wrote {args.out}: {info['n_nodes']} nodes, {info['n_elements']} {info['element']} elements "
         f"({info['element_reason']})")


def cmd_plot_modes(args) -> None:
    from .report import figures as report
    from .io.atomic import replacing_all
    from .io.modes import read_modes

    basis = read_modes(args.modes)
    outputs = [p for p in (args.shapes, args.frequencies) if p]
    with replacing_all(*outputs) as tmps:  # the pictures asked for appear together, or none does
        tmps = dict(zip(outputs, tmps))
        if args.shapes:
            report.plot_mode_shapes(basis, tmps[args.shapes], n=args.n_modes)
        if args.frequencies:
            report.plot_frequencies(basis, tmps[args.frequencies])


def cmd_project(args) -> None:
    from .coding import projection as coding

    p, d, _ = coding.project_file(args.modes, args.displacements, args.out, args.settings, series=args.series)
    for take, r, v, c in zip(d.takes, p.residual, p.valid_fraction, p.condition):
        _log(f"{take}: residual {100 * r:.1f} %, valid {100 * v:.0f} %, condition {c:.3g}")


def cmd_statistics(args) -> None:
    from .coding import projection as coding
    from .io.atomic import replacing_dir

    # The folder's files come from one run: written in a temporary folder that then takes its place.
    with replacing_dir(args.out) as tmp:
        stats, (order, _, _), (ks, natural, coded, held_out) = coding.statistics_files(
            args.modes, args.displacements, args.settings, tmp / "statistics.h5", tmp / "statistics.csv",
            tmp / "semantic.h5", coordinates=tmp / "coordinates.h5")
    for name, n, r in zip(stats.expressions, stats.n_takes, stats.reliability):
        _log(f"{name}: {n} take{'s' if n != 1 else ''}, spread / mean {r:.3f}")
    for line in coding.summary_lines(ks, len(order), natural, coded, held_out):
        _log(line)
    _log(f"wrote {', '.join(str(Path(args.out) / f) for f in STATISTICS_FILES)}")


# What `facemodes statistics --out DIR` writes, as the workflow's statistics rule does per actor.
STATISTICS_FILES = ("coordinates.h5", "statistics.h5", "statistics.csv", "semantic.h5")


def cmd_recognize(args) -> None:
    from .coding import projection as coding

    accuracy, confusion, order, n_takes = coding.recognition_file(args.coordinates, args.out)
    width = max(len(n) for n in order)
    _log(f"leave-one-take-out accuracy {100 * accuracy:.1f} % over {n_takes} takes; true \\ predicted: "
         + " ".join(order))
    for name, row in zip(order, confusion.tolist()):
        _log(f"  {name:<{width}} " + " ".join(f"{v:>{len(o)}}" for v, o in zip(row, order)))


def cmd_plot_series(args) -> None:
    import numpy as np

    from .report import figures

    time_s, labels, confidence = figures.series_figure_file(args.series, args.out, args.statistics, args.modes,
                                                           args.take)
    said = f"wrote {args.out}: {len(time_s)} frames over {time_s[-1] - time_s[0]:.2f} s"
    if labels is not None:
        said += "; " + figures.readings(time_s, labels)
        said += f" (median confidence {np.median(confidence):.2f})"
    _log(said)


def cmd_avatar(args) -> None:
    from .io.atomic import replacing_dir
    from .report import avatar

    out = Path(args.out)
    # The folder is one set: every expression's files and the avatar's, from one run, or the folder as it was.
    with replacing_dir(out) as tmp:
        body = avatar.avatar_files(args.modes, args.semantic, args.displacements, args.rig, args.left, args.right,
                                   tmp, tmp / "avatar.glb", tmp / "avatar.html", tmp / "avatar.png",
                                   tmp / "avatar_fields.png", log=_log)
    _log(f"wrote {out}: {len(body.expressions)} expressions on {body.n_coordinates} semantic coordinates "
         "(avatar.glb, avatar.html; per expression PLY, OBJ, animation, front view)")


def cmd_replay(args) -> None:
    import numpy as np

    from .report import replay

    page = args.out.with_suffix(".html")
    r = replay.replay_files(args.modes, args.semantic, args.sequence, args.rig, args.left, args.right, args.out, page,
                            args.statistics, args.coordinates, title=f"facemodes replay: {args.sequence}", log=_log)
    _log(f"wrote {args.out} and {page}: {len(r.time_s)} frames of {r.take}, replay error median "
         f"{100 * np.median(r.residual):.1f} %")


def cmd_synthesize(args) -> None:
    from .io.coordinates import read_coordinates
    from .coding import projection as coding
    from .io.mesh import write_surface
    from .io.modes import read_modes

    basis = read_modes(args.modes)
    p, takes = read_coordinates(args.coordinates)
    import h5py

    with h5py.File(args.coordinates, "r") as f:
        recorded = f.attrs.get("modes_mesh_sha256")
    if recorded is not None and recorded != basis.provenance["mesh_sha256"]:
        raise ValueError(f"{args.coordinates}: projected on another mesh than {args.modes}'s (modes_mesh_sha256 "
                         f"{str(recorded)[:12]}... against {basis.provenance['mesh_sha256'][:12]}...)")
    if args.take not in takes:
        raise ValueError(f"{args.coordinates}: no take {args.take!r} (has {', '.join(takes)})")
    c = p.coordinates[takes.index(args.take)]
    k = args.n_modes or len(c)
    if k > len(c):
        raise ValueError(f"--n-modes {k}: {args.coordinates} holds only {len(c)} coordinates per take")
    displacement = coding.synthesize(basis.shapes[:k], c[:k])
    if args.out.suffix.lower() == ".ply":  # PLY has no vector properties: meshio would drop the displacement
        from .report.avatar import write_avatar_ply

        write_avatar_ply(args.out, basis.vertices, basis.faces, args.scale * displacement)
    else:
        write_surface(args.out, basis.vertices + args.scale * displacement, basis.faces,
                      point_data={"displacement": args.scale * displacement})
    _log(f"wrote {args.out}: {args.take} from {k} coordinates")


def cmd_info(args) -> None:
    import json

    from .info import describe

    infos = [describe(path) for path in args.files]
    if args.json:
        print(json.dumps([i.as_dict() for i in infos] if len(infos) > 1 else infos[0].as_dict(), indent=2,
                         default=str))
    else:
        print("\n".join(i.text() for i in infos))


def cmd_animate(args) -> None:
    from .report import avatar

    for name, files, source, largest in avatar.animation_files(args.modes, args.coordinates, args.out, args.only,
                                                               args.frames, args.scale, args.n_modes):
        _log(f"{name}: {files['xdmf']} ({args.frames} steps, ParaView) and {files['gif']}, from {source}; "
             f"largest displacement {largest:.2f} mm")


def cmd_live(args) -> None:
    from . import config as cfg
    from .live import session

    cameras = args.left is not None
    left, right = (args.left, args.right) if cameras else (args.left_video, args.right_video)
    if right is None:
        raise ValueError(f"{'--left' if cameras else '--left-video'} {left}: give "
                         f"{'--right' if cameras else '--right-video'} too")
    session.read_live(args.rig, args.neutral, args.modes, left, right, cameras=cameras, statistics_path=args.statistics,
                      surface_path=args.surface, lsl_name=None if args.no_lsl else args.lsl,
                      json_out=None if args.no_json else sys.stdout, paced=not args.as_fast, max_frames=args.frames,
                      wait_s=args.wait, log=_log, **cfg.arguments(args.settings, "read_live"))


class _UsageError(Exception):
    def __init__(self, prog: str, message: str):
        super().__init__(f"{prog}: error: {message}")


class _Parser(argparse.ArgumentParser):
    """argparse's own errors as main()'s one line, not usage text and a SystemExit."""

    def error(self, message):
        raise _UsageError(self.prog, message)


def _size(text: str) -> list[int]:
    try:
        size = [int(v) for v in text.lower().split("x")]
    except ValueError:
        size = []
    if len(size) != 2:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in px, e.g. 1280x1024, not {text!r}")
    return size


OFF = "off"  # an option's word for a null config value (--jpeg off: lossless, over a preset too)


def _comma_list(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def _int_or_off(text: str):
    if text.lower() in (OFF, "none"):
        return OFF
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or {OFF!r}, not {text!r}") from None


def _shown(value) -> str:
    """A value as the command line spells it: a size 640x512, names comma-separated, numbers space-separated."""
    if isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) for v in value):
        return f"{value[0]}x{value[1]}"
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return ",".join(value)
    if isinstance(value, list):
        return " ".join(map(str, value))
    return str(value)


def _setting(s, *flags, key=None, schema=None, help, default=None, aliases=(), **kw):
    """An option that stands for configuration key `key` (or, with no key, a value checked by `schema`): its
    default and its ranges are the schema's (config.schema.yaml), applied once in main() after the --config file,
    so that an option and a config key are checked alike. `default`: the help's words for a default that is not a
    schema value. `aliases`: old spellings that still work, hidden from the help."""
    from . import config as cfg

    sub = cfg.key_schema(key) if key else dict(schema or {})
    if "enum" in sub and "choices" not in kw:
        kw["choices"] = sub["enum"]
    shown = default if default is not None else _shown(sub["default"]) if "default" in sub else None
    text = help + (f" (default: {shown}" if shown is not None else " (") + (f"; config key {key})" if key else ")")
    text = text.replace(" ()", "")
    action = s.add_argument(*flags, default=None, help=text, **kw)
    for alias in aliases:
        s.add_argument(alias, dest=action.dest, default=None, help=argparse.SUPPRESS, **kw)
    s.get_default("settings_table").append((action.dest, "/".join(flags), key, sub))
    return action


def _sub(sub, name: str, **kw):
    s = sub.add_parser(name, **kw)
    s.set_defaults(settings_table=[], outputs_table=[])
    return s


def _output(s, flag: str, folder: bool = False, beside=None, **kw):
    """An option that names something the command writes (a file, or with `folder` a folder it replaces as a
    whole): checked against the command's inputs and probed for writing before the work (io.outputs). `beside`:
    the files written beside it, from its path (a report, a VTU copy), checked alike."""
    action = s.add_argument(flag, type=Path, **kw)
    s.get_default("outputs_table").append((action.dest, flag, folder, beside))
    return action


def _beside_fe_surface(path):
    from .io.fe_surface import report_path, view_path

    return [p for p in (report_path(path), view_path(path)) if p is not None]


def _beside_replay(path):
    if Path(path).suffix.lower() != ".glb":  # the page is named from it: X.glb beside X.html
        raise ValueError(f"--out {path}: a replay is written as a .glb (its viewer page beside it, .html)")
    return [Path(path).with_suffix(".html")]


def _beside_rig(path):
    from .io.rig import cameramodel_path

    return [cameramodel_path(path, side) for side in ("left", "right")]


def _config_option(s, what: str = "") -> None:
    s.add_argument("--config", type=Path, default=None,
                   help=f"YAML configuration{what} (default: none, the schema's defaults)")


def _capture_commands(sub) -> None:
    """The subcommands of the embedded data: the procedural face, the phantom session."""
    s = _sub(sub, "face", help="write the embedded procedural face surface (PLY, mm)")
    _output(s, "--out", required=True, help="the mesh file to write (.ply, .obj, .stl, .vtu)")
    _setting(s, "--nodes", key="face.nodes", type=int, help="node count of the surface")
    _setting(s, "--seed", schema={"type": "integer", "minimum": 0}, type=int, default="the average face",
             help="actor seed")
    s.set_defaults(run=cmd_face)

    s = _sub(sub, "phantom", help="a phantom capture session with its ground truth (images, truth.h5)")
    _output(s, "--out", folder=True, required=True, help="folder for the session (docs/phantom.md)")
    _setting(s, "--seed", key="phantom.seed", type=int, help="seed of the rig, boards, speckles and noise")
    _setting(s, "--actors", schema={"type": "integer", "minimum": 1, "maximum": 1000}, type=int,
             default="as many as the config's face.actors", help="how many actors")
    _setting(s, "--takes", key="phantom.takes", type=int, help="takes per expression")
    _setting(s, "--size", key="phantom.image_size", type=_size, metavar="WxH", help="image size, px")
    _setting(s, "--noise", key="phantom.noise", type=float, help="sensor noise, grey levels (standard deviation)")
    _setting(s, "--frames", key="phantom.frames", type=int,
             help="frames per image, each with its own noise (more than 1: multi-page TIFF, averaged when read)")
    _setting(s, "--frames-per-take", key="phantom.frames_per_take", type=int,
             help="every take a sequence of this many frames (onset, apex, release; the real face only; 0: still)")
    _setting(s, "--fps", key="phantom.fps", type=float, help="the sequence takes' frame rate, frames/s")
    _setting(s, "--video", key="phantom.sequence_video",
             help="a sequence take's frames as folders of PNG frames, or as one video a side (lossless: FFV1 in "
             "Matroska; mp4: lossy)")
    _setting(s, "--camera", key="phantom.camera", choices=["realistic"], default="none",
             help="camera options preset: realistic = vignetting 0.3, gamma 2.2, contrast 0.7, lens blur 0.7 px, 3 "
                  "more grey levels of noise, JPEG 85; the options below given on the command line override it, at "
                  "any value (--vignetting 0: none), and so do config values that differ from their defaults "
                  "(docs/phantom.md)")
    _setting(s, "--vignetting", key="phantom.vignetting", type=float, help="camera option: brightness lost at the corners")
    _setting(s, "--gamma", key="phantom.gamma", type=float, help="camera option: tone curve exponent (1 = linear)")
    _setting(s, "--contrast", key="phantom.contrast", type=float, help="camera option: contrast factor (1 = unchanged)")
    _setting(s, "--lens-blur", key="phantom.lens_blur_px", type=float, help="camera option: lens blur, Gaussian sigma px")
    _setting(s, "--jpeg", key="phantom.jpeg_quality", type=_int_or_off,
             help="camera option: JPEG quality 1-100, or off (lossless)")
    _config_option(s, " (its face and phantom sections)")
    _setting(s, "--face", key="phantom.face",
             help="ict: the real face (ICT-FaceKit); procedural: the analytic face")
    s.set_defaults(run=cmd_phantom)


def _measure_commands(sub) -> None:
    """The subcommands of calibrate, reconstruct, track."""
    s = _sub(sub, "calibrate", help="calibrate the stereo rig from board images (rig file, JSON)")
    s.add_argument("folder", type=Path, help="DATASET/calibration, with left/ and right/ images paired by name")
    _output(s, "--out", required=True, beside=_beside_rig,
            help="the rig file to write (JSON, mm; with mrcal, its .cameramodel files beside it)")
    s.add_argument("--board", default=None, help="e.g. charuco:9x7:20:15:DICT_5X5_100 or chessboard:9x6:25 "
                   "(default: FOLDER/board.json)")
    _setting(s, "--backend", key="calibrate.backend",
             help="opencv, mrcal (mrcal-calibrate-cameras, LENSMODEL_OPENCV8; its .cameramodel files go beside "
             "--out) or auto (mrcal when installed, else opencv)")
    s.set_defaults(run=cmd_calibrate)

    s = _sub(sub, "reconstruct", help="the measured neutral face from a stereo pair (mesh, grid, mm)")
    s.add_argument("rig", type=Path, help="rig file (facemodes calibrate)")
    s.add_argument("left", type=Path, help="the neutral's left image")
    s.add_argument("right", type=Path, help="the neutral's right image")
    _output(s, "--out", folder=True, required=True,
            help="folder for neutral.ply, neutral.h5, left.png, colmap/ (written as one set)")
    s.add_argument("--no-colmap", action="store_true", help="skip the COLMAP workspace (default: write it)")
    _config_option(s, " (its measure section)")
    s.set_defaults(run=cmd_reconstruct)

    s = _sub(sub, "track", help="one take's displacement at every measured neutral point (HDF5)")
    s.add_argument("rig", type=Path, help="rig file (facemodes calibrate), the one the neutral was measured with")
    s.add_argument("neutral", type=Path, help="the folder facemodes reconstruct wrote")
    s.add_argument("take", type=Path, help="the take's folder, with its left and right images (left.png or left.tif, a burst of frames, ...)")
    _output(s, "--out", required=True, help="the take file to write (HDF5)")
    _config_option(s, " (its measure section)")
    s.set_defaults(run=cmd_track)

    s = _sub(sub, "track-sequence", help="a sequence take's displacement at every measured neutral point, frame by "
             "frame (HDF5)")
    s.add_argument("rig", type=Path, help="rig file (facemodes calibrate), the one the neutral was measured with")
    s.add_argument("neutral", type=Path, help="the folder facemodes reconstruct wrote")
    s.add_argument("sequence", type=Path, help="the take's folder, with left/ and right/ folders of numbered "
                   "frames (000001.png, ...), paired by number, or a left and a right video (left.mkv, right.mkv, "
                   "any container FFmpeg reads), paired by frame index")
    s.add_argument("--fps", type=float, default=None, help="the frame rate the frames were recorded at, frames/s "
                   "(default: a video's own; folders of frames need it)")
    _output(s, "--out", required=True, help="the sequence take file to write (HDF5)")
    _config_option(s, " (its measure section)")
    s.set_defaults(run=cmd_track_sequence)


def _surface_commands(sub) -> None:
    """The subcommands of repair and remesh, transfer."""
    s = _sub(sub, "repair", help="the FE surface from the measured neutral (pymeshlab; PLY and a report)")
    s.add_argument("neutral", type=Path, help="the measured neutral mesh (neutral.ply)")
    _output(s, "--out", required=True, beside=_beside_fe_surface,
            help="the FE surface to write (PLY; its report and a VTU copy beside it)")
    _setting(s, "--nodes", key="repair.target_nodes", type=int, aliases=("--target-nodes",),
             help="node count of the FE surface")
    _config_option(s, " (its repair section)")
    s.set_defaults(run=cmd_repair)

    s = _sub(sub, "transfer", help="a tracked take's displacement on the FE surface's nodes (HDF5)")
    s.add_argument("surface", type=Path, help="the FE surface (facemodes repair)")
    s.add_argument("neutral", type=Path, help="the measured neutral mesh the take was tracked from")
    s.add_argument("take_file", type=Path, help="the take file (facemodes track), or a sequence take file "
                   "(facemodes track-sequence: one take per frame, TAKE#000001, ...)")
    _output(s, "--out", required=True, help="the displacements file to write (HDF5)")
    s.add_argument("--name", required=True, help="the take's name, e.g. smile/take1")
    _config_option(s, " (its repair section)")
    s.set_defaults(run=cmd_transfer)


def _population_commands(sub) -> None:
    """The subcommands of the population route: template, register, carry, population-face, population-takes,
    transfer-expression, recognize-population."""
    s = _sub(sub, "template", help="the template face: the face model's generic neutral, or one's own, remeshed "
             "(PLY, mm)")
    _output(s, "--out", required=True, beside=_beside_fe_surface,
            help="the template to write (PLY; its report and a VTU copy beside it)")
    s.add_argument("--from", dest="source", type=Path, default=None,
                   help="a template of one's own: an open triangle surface of a face in mm, any mesh format "
                   "meshio reads (default: the face model's generic neutral)")
    _setting(s, "--nodes", key="repair.target_nodes", type=int, help="node count of the template")
    _config_option(s, " (its repair section)")
    s.set_defaults(run=cmd_template)

    s = _sub(sub, "register", help="a template face registered onto an actor's FE surface: the correspondence "
             "(HDF5) and the registered template (PLY)")
    s.add_argument("template", type=Path, help="the template (facemodes template, or any open face surface in mm)")
    s.add_argument("surface", type=Path, help="the actor's FE surface (facemodes repair)")
    _output(s, "--out", required=True, beside=_beside_correspondence,
            help="the correspondence file to write (HDF5; the registered template's PLY beside it)")
    _setting(s, "--shape-modes", key="registration.shape_modes", type=int,
             help="the default template's face-model identity modes fitted first (0: none)")
    _output(s, "--figure", default=None, help="also draw the registered template by its distance to the surface "
            "(PNG; default: not drawn)")
    _config_option(s, " (its registration section)")
    s.set_defaults(run=cmd_register)

    s = _sub(sub, "carry", help="an actor's takes carried onto the template's nodes (displacements HDF5)")
    s.add_argument("correspondence", type=Path, help="the actor's correspondence file (facemodes register)")
    s.add_argument("surface", type=Path, help="the actor's FE surface it registers onto")
    s.add_argument("displacements", type=Path, help="the actor's takes on that surface (displacements file)")
    s.add_argument("--actor", required=True, help="the actor's name: the takes become ACTOR/expression/take")
    _output(s, "--out", required=True, help="the displacements file on the template to write (HDF5)")
    _config_option(s)
    s.set_defaults(run=cmd_carry)

    s = _sub(sub, "population-face", help="the population's face: the mean of the registered actors (PLY, mm)")
    s.add_argument("template", type=Path, help="the template the actors were registered with")
    s.add_argument("--correspondences", type=Path, nargs="+", required=True, help="each actor's correspondence file")
    _output(s, "--out", required=True, beside=_beside_fe_surface,
            help="the population's face to write (PLY; its report and a VTU copy beside it)")
    _config_option(s)
    s.set_defaults(run=cmd_population_face)

    s = _sub(sub, "population-takes", help="every actor's carried takes on the population's face (HDF5)")
    s.add_argument("template", type=Path, help="the template the takes were carried onto")
    s.add_argument("face", type=Path, help="the population's face (facemodes population-face)")
    s.add_argument("--takes", type=Path, nargs="+", required=True,
                   help="each actor's carried takes (facemodes carry)")
    _output(s, "--out", required=True, help="the population's takes to write (displacements HDF5)")
    _config_option(s)
    s.set_defaults(run=cmd_population_takes)

    s = _sub(sub, "transfer-expression", help="one actor's expression (a take, or its mean) on another actor's "
             "face, through the population's template: avatar PLY and VTU, glTF, viewer page")
    s.add_argument("modes", type=Path, help="the population's modes (on its face)")
    s.add_argument("coordinates", type=Path, help="the population's coordinates (facemodes project)")
    s.add_argument("correspondence", type=Path, help="the target actor's correspondence file (facemodes register)")
    s.add_argument("surface", type=Path, help="the target actor's FE surface")
    s.add_argument("--expression", required=True,
                   help="ACTOR/EXPRESSION/TAKE (a take), or ACTOR/EXPRESSION (the mean of that actor's takes)")
    _output(s, "--out", folder=True, required=True,
            help="folder for NAME.ply, NAME.vtu, transfer.glb, transfer.html (written as one set)")
    s.add_argument("--takes", type=Path, default=None,
                   help="the population's takes on its face (facemodes population-takes): the expression is coded "
                   "again with the other actors' coordinates as a prior, which fills where the source was not "
                   "measured (default: its coordinates as projected)")
    s.add_argument("--rig", type=Path, default=None, help="the rig file, for the texture (default: untextured)")
    s.add_argument("--left", type=Path, default=None,
                   help="the target's neutral left image (the texture; default: none, untextured)")
    s.add_argument("--right", type=Path, default=None,
                   help="the target's neutral right image (default: none, untextured)")
    s.set_defaults(run=cmd_transfer_expression)

    s = _sub(sub, "recognize-population", help="leave-one-actor-out recognition of a population's coordinates, and "
             "how much of each expression's spread is the person (CSV tables)")
    s.add_argument("coordinates", type=Path, help="the population's coordinates (facemodes project on its modes)")
    _output(s, "--out", required=True, help="the confusion matrix to write (CSV)")
    _output(s, "--spread", required=True, help="the between- and within-actor spread per expression to write (CSV)")
    s.set_defaults(run=cmd_recognize_population)


def _beside_correspondence(path):
    from .io.correspondence import surface_path

    return [surface_path(path)]


def _fem_commands(sub) -> None:
    """The subcommands of the shell model: modes, fit-model, deck, plot-modes."""
    s = _sub(sub, "modes", help="the natural modal basis of a surface (HDF5)")
    s.add_argument("mesh", type=Path, help="triangle surface meshio reads (PLY, OBJ, STL, VTU...), mm")
    _output(s, "--out", required=True, help="the modes file to write (HDF5)")
    _setting(s, "--n-modes", key="modes.n_modes", type=int, help="how many modes")
    _setting(s, "--solver", key="modes.solver", help="eigen solver")
    _setting(s, "--basis", key="modes.basis",
             help="shell (the face's shell model's natural modes) or laplace-beltrami (the generic smooth basis)")
    _setting(s, "--learned-directions", key="modes.learned_directions", type=int,
             help="with --basis laplace-beltrami: this many principal directions of the takes first (needs "
                  "--displacements)")
    _setting(s, "--softening", key="modes.softening", type=float,
             help="lower the stiffness along the takes' motion by this fraction (0-1; needs --displacements)")
    _setting(s, "--softening-weighting", key="modes.softening_weighting",
             help="share the softening among the takes' directions by their energy, every take scaled alike "
             "(normalized), as measured (variance), or evenly (uniform)")
    _setting(s, "--softening-mirrored", key="modes.softening_mirrored", action=argparse.BooleanOptionalAction,
             help="soften along the takes' mirror images through the face's mid-plane too")
    s.add_argument("--displacements", type=Path, nargs="+", default=None,
                   help="the actor's takes on the surface (displacements files), to soften the model along (default: none; "
                   "required with a softening)")
    _config_option(s)
    _output(s, "--vtu", default=None,
            help="also write the modes as VTU point data, as one set with --out (default: not written)")
    s.set_defaults(run=cmd_modes)

    s = _sub(sub, "fit-model", help="the shell model (thickness, soft region's thickness and stiffness, border) "
             "fitted to an actor's takes, as a YAML configuration fragment")
    s.add_argument("mesh", type=Path, help="the actor's FE surface (facemodes repair), mm")
    s.add_argument("displacements", type=Path, nargs="+",
                   help="the actor's takes on that surface (displacements files, facemodes transfer)")
    _output(s, "--out", required=True, help="the fitted model, a YAML fragment for --config")
    _output(s, "--figure", default=None, help="PNG: error against k for the fitted model, the "
                                              "configured one and the Laplace-Beltrami reference (default: not drawn)")
    _setting(s, "--k", key="fit.k", type=int, nargs="+",
             help="coordinate counts whose mean error the fit minimises (those above --n-modes left out)")
    _setting(s, "--n-modes", key="modes.n_modes", type=int, help="the modes the fitted model is for")
    _setting(s, "--boundaries", key="fit.boundaries", type=_comma_list,
             help="border conditions to try, comma-separated (clamped, pinned, mixed, free)")
    _setting(s, "--max-evaluations", key="fit.max_evaluations", type=int, help="models solved per border condition")
    _setting(s, "--map-exponents", key="fit.map_exponents", type=float, nargs="*",
             help="stiffness map exponents to try on top of the model found, each cross-validated by expression; "
                  "the map is kept when it codes held-out expressions better (none given: no map)")
    _setting(s, "--softenings", key="fit.softenings", type=float, nargs="*",
             help="softenings along the takes to try (modes.softening), each with one expression left out at a "
                  "time; kept when held-out expressions are coded better (none given: no softening)")
    _config_option(s)
    s.set_defaults(run=cmd_fit_model)

    s = _sub(sub, "deck", help="write the shell model as a CalculiX input deck")
    s.add_argument("mesh", type=Path, help="triangle surface meshio reads (PLY, OBJ, STL, VTU...), mm")
    _output(s, "--out", required=True, help="the deck to write (.inp)")
    _setting(s, "--n-modes", key="modes.n_modes", type=int, help="how many modes the deck asks ccx for")
    _config_option(s)
    s.set_defaults(run=cmd_deck)

    s = _sub(sub, "plot-modes", help="pictures of a modes file")
    s.add_argument("modes", type=Path, help="the modes file (facemodes modes)")
    _output(s, "--shapes", help="PNG of the first mode shapes (default: not drawn)")
    _output(s, "--frequencies", help="PNG of frequency against mode number (default: not drawn)")
    _setting(s, "--n-modes", schema={"type": "integer", "minimum": 1, "maximum": 100, "default": 6}, type=int,
             aliases=("-n",), help="how many mode shapes to draw")
    s.set_defaults(run=cmd_plot_modes)


def _coding_commands(sub) -> None:
    """The subcommands of project, statistics, recognize."""
    s = _sub(sub, "project", help="coordinates of every take in a modal basis")
    s.add_argument("modes", type=Path, help="the modes file (facemodes modes)")
    s.add_argument("displacements", type=Path, nargs="+",
                   help="displacements files (HDF5, facemodes transfer) or takes as VTU point data: their takes "
                        "together, each file checked against the modes file's mesh")
    _output(s, "--out", required=True,
            help="coordinates file: .h5 (HDF5, every field and the frequencies) or .csv (one row per take)")
    _output(s, "--series", default=None,
            help="also a sequence take's coordinates as a time series (CSV, one row per frame and mode; the "
            "displacements are its frames: facemodes transfer of a sequence take file; default: none)")
    _setting(s, "--tikhonov", key="coding.tikhonov", type=float,
             help="Tikhonov weight, relative to the mean diagonal of the normal matrix")
    _setting(s, "--energy", key="coding.energy", type=float,
             help="strain-energy weight that fills a take's unmeasured nodes, relative to the mean diagonal of the "
             "normal matrix")
    _setting(s, "--method", key="coding.method", help="projection")
    _config_option(s, " (its coding section)")
    s.set_defaults(run=cmd_project)

    s = _sub(sub, "statistics", help="an actor's expression statistics and semantic basis from its takes (HDF5, "
                                     "CSV)")
    s.add_argument("modes", type=Path, help="the actor's modes file (facemodes modes)")
    s.add_argument("displacements", type=Path, nargs="+",
                   help="the actor's takes on its FE surface (displacements files, facemodes transfer)")
    _output(s, "--out", folder=True, required=True,
            help=f"folder for {', '.join(STATISTICS_FILES)} (written as one set)")
    _setting(s, "--tikhonov", key="coding.tikhonov", type=float,
             help="Tikhonov weight of the projection, relative to the mean diagonal of the normal matrix")
    _setting(s, "--method", key="coding.method", help="projection")
    _config_option(s, " (its coding section)")
    s.set_defaults(run=cmd_statistics)

    s = _sub(sub, "recognize", help="leave-one-take-out recognition of an actor's expressions from their coordinates")
    s.add_argument("coordinates", type=Path, help="the actor's coordinates file (facemodes project or statistics)")
    _output(s, "--out", default=None, help="the confusion table to write (CSV; default: none)")
    s.set_defaults(run=cmd_recognize)


def _report_commands(sub) -> None:
    """The subcommands of synthesis, the avatar, any file, animations."""
    s = _sub(sub, "synthesize", help="a take's expression surface rebuilt from its coordinates (PLY, mm)")
    s.add_argument("modes", type=Path, help="the modes file the coordinates were projected on")
    s.add_argument("coordinates", type=Path, help="the coordinates file (facemodes project)")
    s.add_argument("--take", required=True, help="the take's name, e.g. smile/take1")
    _output(s, "--out", required=True, help="the surface to write (PLY, mm)")
    _setting(s, "--n-modes", schema={"type": "integer", "minimum": 1}, type=int, default="all",
             help="keep the first N coordinates only")
    _setting(s, "--scale", schema={"type": "number", "default": 1.0}, type=float, help="exaggerate the displacement")
    s.set_defaults(run=cmd_synthesize)

    s = _sub(sub, "plot-series", help="a sequence take's coordinates against time, and with the actor's statistics "
             "the expression read from each frame (PNG)")
    s.add_argument("series", type=Path, help="the time series (facemodes project --series)")
    _output(s, "--out", required=True, help="the figure to write (PNG)")
    s.add_argument("--statistics", type=Path, default=None,
                   help="the actor's statistics (facemodes statistics: statistics.h5), to read each frame's "
                   "expression (default: coordinates only)")
    s.add_argument("--take", default=None, help="the sequence take to draw (default: the table's only one)")
    _setting(s, "--modes", schema={"type": "integer", "minimum": 1, "maximum": 20, "default": 6}, type=int,
             help="how many modes' coordinates to draw")
    s.set_defaults(run=cmd_plot_series)

    s = _sub(sub, "avatar", help="the actor's avatar from its semantic basis, textured by the neutral image "
             "(glTF with morph targets, an HTML viewer, per expression PLY, OBJ and animation), as the workflow's "
             "synthesis rule makes it")
    s.add_argument("modes", type=Path, help="the actor's modes file (facemodes modes)")
    s.add_argument("semantic", type=Path, help="the actor's semantic basis (semantic.h5, facemodes statistics)")
    s.add_argument("displacements", type=Path, help="the actor's takes (one displacements file)")
    s.add_argument("rig", type=Path, help="the calibrated rig (facemodes calibrate)")
    s.add_argument("left", type=Path, help="the neutral's left image")
    s.add_argument("right", type=Path, help="the neutral's right image")
    _output(s, "--out", folder=True, required=True, help="the folder to write (new, empty, or an earlier avatar)")
    s.set_defaults(run=cmd_avatar)

    s = _sub(sub, "replay", help="a sequence take played on the actor's avatar: glTF with its frames as an "
             "animation of the morph weights, and the viewer page with a time slider, as the workflow's replay rule "
             "makes them")
    s.add_argument("modes", type=Path, help="the actor's modes file (facemodes modes)")
    s.add_argument("semantic", type=Path, help="the actor's semantic basis (semantic.h5, facemodes statistics)")
    s.add_argument("sequence", type=Path, help="the sequence take's frames on the FE surface (facemodes transfer of "
                   "a sequence take: displacement.h5)")
    s.add_argument("rig", type=Path, help="the calibrated rig (facemodes calibrate)")
    s.add_argument("left", type=Path, help="the neutral's left image")
    s.add_argument("right", type=Path, help="the neutral's right image")
    _output(s, "--out", required=True, beside=_beside_replay,
            help="the .glb to write; the viewer page is written beside it (.html)")
    s.add_argument("--statistics", type=Path, default=None,
                   help="the actor's statistics (statistics.h5), to name each frame's expression; with "
                   "--coordinates (default: none, the frames not named)")
    s.add_argument("--coordinates", type=Path, default=None,
                   help="the frames' coordinates (facemodes project of the sequence's displacements: .h5; default: "
                   "none)")
    s.set_defaults(run=cmd_replay)

    s = _sub(sub, "info", help="what a facemodes file is: format, version, contents and provenance")
    s.add_argument("files", type=Path, nargs="+", metavar="FILE",
                   help="any file facemodes writes (rig JSON, neutral/take/displacements/modes/coordinates/"
                   "statistics/semantic/truth HDF5, the CSV tables, meshes) or a reconstruct / COLMAP folder")
    s.add_argument("--json", action="store_true", help="print JSON instead of text (default: text)")
    s.set_defaults(run=cmd_info)

    s = _sub(sub, "animate", help="neutral-to-expression animations: XDMF time series (ParaView) and GIF")
    s.add_argument("modes", type=Path, help="the actor's modes file")
    s.add_argument("coordinates", type=Path,
                   help="a semantic basis file (animates the actor's mean expression fields, all of their "
                   "motion), a statistics file (the expressions' mean coordinates in the natural modes) or a "
                   "coordinates file (its takes)")
    _output(s, "--out", required=True, help="folder for NAME.xdmf, NAME.h5 and NAME.gif")
    s.add_argument("--only", nargs="+", default=None, metavar="NAME",
                   help="these expressions or takes only, e.g. smile or smile/take1 (default: all)")
    _setting(s, "--frames", schema={"type": "integer", "minimum": 2, "maximum": 1000, "default": 12}, type=int,
             help="steps from neutral to expression")
    _setting(s, "--n-modes", schema={"type": "integer", "minimum": 1}, type=int, default="all",
             help="use the first N coordinates only")
    _setting(s, "--scale", schema={"type": "number", "default": 1.0}, type=float, help="exaggerate the displacement")
    s.set_defaults(run=cmd_animate)


def _live_commands(sub) -> None:
    """The live reader."""
    s = _sub(sub, "live", help="read a face live from a stereo stream (two cameras, or two video files played at "
             "their rate): per frame its coordinates and expression, on a Lab Streaming Layer outlet and as JSON "
             "lines on stdout")
    s.add_argument("rig", type=Path, help="rig file (facemodes calibrate), the one the neutral was measured with")
    s.add_argument("neutral", type=Path, help="the folder facemodes reconstruct wrote, at the stream's image size")
    s.add_argument("modes", type=Path, help="the actor's modes file (facemodes modes or fit-model)")
    source = s.add_mutually_exclusive_group(required=True)
    source.add_argument("--left", help="the left camera: an OpenCV device index (0, 1, ...) or a stream URL (default: none; "
                        "this or --left-video)")
    source.add_argument("--left-video", type=Path, help="the left video file (any container FFmpeg reads; default: none, this or --left)")
    s.add_argument("--right", help="the right camera (with --left; default: none)")
    s.add_argument("--right-video", type=Path, help="the right video file (with --left-video; default: none)")
    s.add_argument("--surface", type=Path, default=None,
                   help="the FE surface of the modes (default: face.ply beside the modes file)")
    s.add_argument("--statistics", type=Path, default=None,
                   help="the actor's statistics (statistics.h5), to recognise each frame's expression (default: "
                   "coordinates only)")
    s.add_argument("--lsl", default="facemodes", help="the LSL stream's name (default: facemodes)")
    s.add_argument("--no-lsl", action="store_true", help="no LSL outlet: JSON lines only (default: both)")
    _setting(s, "--wait", schema={"type": "number", "minimum": 0, "default": 0}, type=float,
             help="seconds to wait for an LSL inlet before reading (LSL keeps no samples for inlets that connect "
             "later)")
    s.add_argument("--no-json", action="store_true", help="no JSON lines on stdout: the LSL outlet only (default: both)")
    s.add_argument("--as-fast", action="store_true",
                   help="read video files' every frame, each when the one before is published (default: at "
                   "their rate, dropping what the reader cannot keep up with)")
    _setting(s, "--frames", schema={"type": "integer", "minimum": 1}, type=int, default="until the source ends "
             "or Ctrl-C", help="stop after this many frames of the source")
    _setting(s, "--points", key="live.points", type=int, help="at most this many neutral points tracked per frame")
    _setting(s, "--n-modes", key="live.n_modes", type=int, help="coordinates coded and published per frame")
    _setting(s, "--sparse-subsets", key="live.sparse_subsets", action=argparse.BooleanOptionalAction,
             help="each subset matched on half its pixels, a checkerboard's")
    _config_option(s, " (its live, measure, repair and coding sections)")
    s.set_defaults(run=cmd_live)


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="facemodes", description=__doc__)
    p.add_argument("--version", action="version", version=f"facemodes {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    _capture_commands(sub)
    _measure_commands(sub)
    _surface_commands(sub)
    _population_commands(sub)
    _fem_commands(sub)
    _coding_commands(sub)
    _report_commands(sub)
    _live_commands(sub)
    return p


def _get(config: dict, key: str):
    for part in key.split("."):
        config = config[part]
    return config


def _set(config: dict, key: str, value) -> None:
    *parents, last = key.split(".")
    for part in parents:
        config = config.setdefault(part, {})
    config[last] = value


def _apply_settings(args) -> None:
    """The command line over the --config file over the schema's defaults, each option checked by its key's
    schema: `args.settings` is the validated configuration, and every option holds the value that runs."""
    from . import config as cfg

    config = cfg.load(getattr(args, "config", None))
    args.given = set()  # the options given on the command line, whatever their value (over a preset, say)
    for dest, flags, key, sub in getattr(args, "settings_table", []):  # subcommands made without _sub have none
        value = getattr(args, dest)
        if value is not None:
            args.given.add(dest)
        if value is None:
            if key is not None:
                setattr(args, dest, _get(config, key))
            elif "default" in sub:
                setattr(args, dest, sub["default"])
            continue
        if value is OFF:
            value = None
            setattr(args, dest, None)
        cfg.check_value(value, sub, f"{flags} {_shown(value)}")
        if key is not None:
            _set(config, key, value)
    args.settings = config


def _check_outputs(args) -> None:
    """Before any work: no output over an input, and every output's folder writable (io.outputs)."""
    from .io import outputs as io_outputs

    table = getattr(args, "outputs_table", [])
    marked = {dest for dest, *_ in table}
    inputs = {}
    for dest, value in vars(args).items():
        values = value if isinstance(value, list) else [value]
        if dest not in marked and values and all(isinstance(v, Path) for v in values):
            inputs[dest] = values
    chosen = {}
    for dest, flag, folder, beside in table:
        path = getattr(args, dest)
        if path is not None:
            chosen[flag] = (path, folder)
            chosen.update({f"{flag}'s {p.name}": (p, False) for p in (beside(path) if beside else [])})
    io_outputs.check_outputs(inputs, chosen)
    for flag, (path, _) in chosen.items():
        io_outputs.probe_folder(flag, path)


def main(argv=None) -> int:
    try:
        args = parser().parse_args(argv)
    except _UsageError as exc:
        print(exc, file=sys.stderr)
        return 2
    try:
        _apply_settings(args)
        _check_outputs(args)
        args.run(args)
    except KeyboardInterrupt:  # Ctrl-C: the writers have removed their temporaries; one line, as for SIGTERM's exit
        print(f"facemodes {args.command}: cancelled (Ctrl-C); files written before stay, none half-written",
              file=sys.stderr)
        return 128 + 2
    except Exception as exc:
        # Bad input is a ValueError or an OSError, or ccx's CalculixError (imported here, not before the command
        # runs: every command would pay for numpy and the rest it imports).
        from .fem.calculix import CalculixError

        if isinstance(exc, (ValueError, OSError, CalculixError)):
            message = " ".join(str(exc).split()) or type(exc).__name__
            print(f"facemodes {args.command}: error: {message}", file=sys.stderr)
            return 2
        if os.environ.get("FACEMODES_TRACEBACK"):  # not a bad input: a fault; one line still, the traceback on request
            raise
        message = " ".join(str(exc).split())
        print(f"facemodes {args.command}: error: unexpected {type(exc).__name__}: {message} (set FACEMODES_TRACEBACK=1 "
              f"to see where)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
