from facemodes.measure import calibrate
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    rig = calibrate.calibrate_folder(snakemake.input.calibration, snakemake.output.rig,
                                     backend=snakemake.params.backend, log=print)
    print(f"{rig.backend}: RMS {rig.rms_px:.3f} px, epipolar RMS {rig.epipolar_rms_px:.3f} px")
