rule reconstruct:
    """The actor's measured neutral face: rectification, SGBM seed, IC-GN refinement, triangulation; a mesh on
    the left image's grid with its holes left open, and the measurement grid that tracking starts from.
    """
    input:
        unpack(neutral_images),
        rig="results/rig.json",
        code=package_code("reconstruct"),
    output:
        mesh="results/{actor}/neutral/neutral.ply",
        grid="results/{actor}/neutral/neutral.h5",
        image="results/{actor}/neutral/left.png",
        colmap=directory("results/{actor}/neutral/colmap"),
    log:
        "logs/reconstruct/{actor}.log",
    benchmark:
        "benchmarks/reconstruct/{actor}.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    params:
        measure=config["measure"],
    script:
        "../../scripts/reconstruct.py"


rule track:
    """One take: the neutral's material points found again in the take's images (temporal and stereo IC-GN), a
    displacement per measured neutral vertex and a mask where correlation failed.
    """
    input:
        unpack(take_images),
        rig="results/rig.json",
        grid="results/{actor}/neutral/neutral.h5",
        image="results/{actor}/neutral/left.png",
        code=package_code("track"),
    output:
        take="results/{actor}/takes/{expression}/{take}/track.h5",
    log:
        "logs/track/{actor}/{expression}/{take}.log",
    benchmark:
        "benchmarks/track/{actor}/{expression}/{take}.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=3000,
        runtime=20,
    params:
        measure=config["measure"],
    script:
        "../../scripts/track.py"
