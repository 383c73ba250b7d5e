rule repair:
    """The FE surface of the actor's neutral: the measured mesh cleaned, its holes filled and faired, its border
    smoothed, remeshed to the target node count (pymeshlab); which nodes lie in filled holes; a report.
    """
    input:
        neutral="results/{actor}/neutral/neutral.ply",
        code=package_code("repair"),
    output:
        mesh="results/{actor}/face.ply",
        report="results/{actor}/face.repair.json",
        view="results/{actor}/face.vtu",
    log:
        "logs/repair/{actor}.log",
    benchmark:
        "benchmarks/repair/{actor}.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        repair=config["repair"],
    script:
        "../../scripts/repair.py"


rule transfer:
    """One take's measured displacement carried onto the FE surface's nodes, with its validity mask."""
    input:
        mesh="results/{actor}/face.ply",
        neutral="results/{actor}/neutral/neutral.ply",
        take="results/{actor}/takes/{expression}/{take}/track.h5",
        code=package_code("transfer"),
    output:
        displacements="results/{actor}/takes/{expression}/{take}/displacement.h5",
    log:
        "logs/transfer/{actor}/{expression}/{take}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        repair=config["repair"],
        name=lambda wildcards: f"{wildcards.expression}/{wildcards.take}",
    script:
        "../../scripts/transfer.py"


rule gather_displacements:
    """The actor's takes in one displacements file (takes x nodes x 3, mask), which the coding stage reads."""
    input:
        takes=actor_take_files("displacement.h5"),
        code=package_code("gather_displacements"),
    output:
        displacements="results/{actor}/displacements.h5",
    log:
        "logs/gather_displacements/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../../scripts/gather_displacements.py"


rule accuracy:
    """On the phantom: the measured neutral, the FE surface and every take's displacements against the truth."""
    input:
        truth=f"{PHANTOM}/truth.h5",
        neutral="results/{actor}/neutral/neutral.ply",
        mesh="results/{actor}/face.ply",
        displacements="results/{actor}/displacements.h5",
        code=package_code("accuracy"),
    output:
        table=report(
            "results/{actor}/accuracy.csv",
            caption="../report/accuracy.rst",
            category="Measurement accuracy",
            subcategory="{actor}",
            labels={"actor": "{actor}", "table": "accuracy (CSV)"},
        ),
    log:
        "logs/accuracy/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../../scripts/accuracy.py"
