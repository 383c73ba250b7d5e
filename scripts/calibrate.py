from pathlib import Path

from facemodes import calibrate, report
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    folder = Path(snakemake.input.session) / "calibration"
    rig = calibrate.calibrate_opencv(folder, calibrate.read_board_json(folder / "board.json"), log=print)
    calibrate.write_rig(snakemake.output.rig, rig)
    report.plot_calibration(rig, snakemake.output.figure)
    print(f"RMS {rig['rms_px']:.3f} px, epipolar RMS {rig['epipolar_rms_px']:.3f} px")
