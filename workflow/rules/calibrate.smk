rule calibrate:
    """The stereo rig from the session's board images, once per rig."""
    input:
        calibration=CALIBRATION,
        code=package_code("calibrate"),
    output:
        rig="results/rig.json",
    log:
        "logs/calibrate.log",
    benchmark:
        "benchmarks/calibrate.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        backend=config["calibrate"]["backend"],
    script:
        "../../scripts/calibrate.py"


rule plot_calibration:
    """Per-view reprojection errors of the rig's calibration."""
    input:
        rig="results/rig.json",
        code=package_code("plot_calibration"),
    output:
        figure=report(
            "results/figures/calibration.png",
            caption="../report/calibration.rst",
            category="Rig calibration",
        ),
    log:
        "logs/plot_calibration.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../../scripts/plot_calibration.py"
