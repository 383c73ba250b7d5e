# Sequence takes (docs/measurement-files.md): folders of numbered frames, tracked frame by frame against the
# actor's neutral, carried onto its FE surface as one take per frame, coded in its basis as a time series, and read
# frame by frame with the statistics of its still takes.


rule track_sequence:
    """A sequence take: every frame tracked against the neutral, each started from the frame before."""
    input:
        unpack(sequence_frames),
        rig="results/rig.json",
        grid="results/{actor}/neutral/neutral.h5",
        image="results/{actor}/neutral/left.png",
        code=package_code("track_sequence"),
    output:
        take="results/{actor}/sequences/{expression}/{take}/track.h5",
    log:
        "logs/track_sequence/{actor}/{expression}/{take}.log",
    benchmark:
        "benchmarks/track_sequence/{actor}/{expression}/{take}.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=120,
    params:
        measure=config["measure"],
        fps=sequence_fps,
    script:
        "../../scripts/track_sequence.py"


rule transfer_sequence:
    """A sequence take's frames carried onto the FE surface's nodes: one take per frame, with the frames' times."""
    input:
        mesh="results/{actor}/face.ply",
        neutral="results/{actor}/neutral/neutral.ply",
        take="results/{actor}/sequences/{expression}/{take}/track.h5",
        code=package_code("transfer"),
    output:
        displacements="results/{actor}/sequences/{expression}/{take}/displacement.h5",
    log:
        "logs/transfer_sequence/{actor}/{expression}/{take}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        repair=config["repair"],
        name=lambda wildcards: f"{wildcards.expression}/{wildcards.take}",
    script:
        "../../scripts/transfer.py"


rule series:
    """A sequence take's frames coded in its actor's basis: the coordinates file, and the time series table."""
    input:
        modes="results/{actor}/modes.h5",
        displacement="results/{actor}/sequences/{expression}/{take}/displacement.h5",
        code=package_code("series"),
    output:
        coordinates="results/{actor}/sequences/{expression}/{take}/coordinates.h5",
        series="results/{actor}/sequences/{expression}/{take}/series.csv",
    log:
        "logs/series/{actor}/{expression}/{take}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        coding=config["coding"],
    script:
        "../../scripts/series.py"


rule plot_series:
    """A sequence take's coordinates against time, and the expression read from each frame."""
    input:
        series="results/{actor}/sequences/{expression}/{take}/series.csv",
        statistics="results/{actor}/statistics.h5",
        code=package_code("plot_series"),
    output:
        figure=report(
            "results/{actor}/sequences/{expression}/{take}/series.png",
            caption="../report/series.rst",
            category="Sequences",
            subcategory="{actor}",
            labels={"actor": "{actor}", "take": "{expression}/{take}"},
        ),
    log:
        "logs/plot_series/{actor}/{expression}/{take}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        modes=config["report"]["coordinate_modes"],
    script:
        "../../scripts/plot_series.py"


rule replay:
    """A sequence take played on the actor's avatar: the frames as a glTF animation of the morph weights, and the
    viewer page with a time slider and each frame's expression."""
    input:
        unpack(neutral_images),
        modes="results/{actor}/modes.h5",
        semantic="results/{actor}/semantic.h5",
        statistics="results/{actor}/statistics.h5",
        displacement="results/{actor}/sequences/{expression}/{take}/displacement.h5",
        coordinates="results/{actor}/sequences/{expression}/{take}/coordinates.h5",
        rig="results/rig.json",
        code=package_code("replay"),
    output:
        glb="results/{actor}/sequences/{expression}/{take}/replay.glb",
        viewer="results/{actor}/sequences/{expression}/{take}/replay.html",
    log:
        "logs/replay/{actor}/{expression}/{take}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../../scripts/replay.py"
