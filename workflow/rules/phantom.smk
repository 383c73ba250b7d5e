rule phantom:
    """The embedded capture session: calibration boards, every actor's neutral and takes, and the ground truth."""
    input:
        code=package_code("phantom"),
        face_data=os.path.join(ROOT, "src", "facemodes", "data", "ict_face.npz"),
    output:
        truth=f"{PHANTOM}/truth.h5",
        calibration=directory(f"{PHANTOM}/calibration"),
        images=phantom_images(),
    log:
        "logs/phantom.log",
    benchmark:
        "benchmarks/phantom.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    params:
        phantom=config["phantom"],
        actors=ACTORS,
    script:
        "../../scripts/phantom.py"
