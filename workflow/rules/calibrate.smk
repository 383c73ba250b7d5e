rule calibrate:
    """The stereo rig from the session's board images (OpenCV path), once per rig."""
    input:
        session="resources/phantom",
        code=package_code("calibrate", "phantom", "report"),
    output:
        rig="results/rig.json",
        figure=report(
            "results/figures/calibration.png",
            caption="../report/calibration.rst",
            category="Rig calibration",
        ),
    log:
        "logs/calibrate.log",
    benchmark:
        "benchmarks/calibrate.tsv"
    conda:
        "../../envs/facemodes.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../../scripts/calibrate.py"
