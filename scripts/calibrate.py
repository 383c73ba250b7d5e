from pathlib import Path

from facemodes.measure import calibrate
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    folder = Path(snakemake.input.calibration)
    rig = calibrate.calibrate(folder, calibrate.read_board_json(folder / "board.json"),
                              backend=snakemake.params.backend, log=print)
    calibrate.write_rig(snakemake.output.rig, rig)
    print(f"{rig['backend']}: RMS {rig['rms_px']:.3f} px, epipolar RMS {rig['epipolar_rms_px']:.3f} px")
