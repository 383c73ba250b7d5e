rule project:
    """Every take's coordinates in the actor's modal basis."""
    input:
        modes="results/{actor}/modes.h5",
        displacements="results/{actor}/displacements.h5",
        code=package_code("coding", "displacements", "modes_file"),
    output:
        coordinates="results/{actor}/coordinates.h5",
    log:
        "logs/project/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    resources:
        mem_mb=2000,
        runtime=5,
    params:
        coding=config["coding"],
    script:
        "../../scripts/project.py"


rule statistics:
    """Mean and spread of every coordinate per expression, the reliability of each expression; the semantic basis
    (the mean expressions first) and the error against the number of coordinates kept, natural and semantic.
    """
    input:
        modes="results/{actor}/modes.h5",
        displacements="results/{actor}/displacements.h5",
        coordinates="results/{actor}/coordinates.h5",
        code=package_code("coding", "report"),
    output:
        statistics="results/{actor}/statistics.h5",
        table="results/{actor}/statistics.csv",
        semantic="results/{actor}/semantic.h5",
        coordinates_figure=report(
            "results/{actor}/figures/coordinates.png",
            caption="../report/coordinates.rst",
            category="Expression coding",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "coordinates"},
        ),
        truncation_figure=report(
            "results/{actor}/figures/truncation.png",
            caption="../report/truncation.rst",
            category="Expression coding",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "error against k"},
        ),
    log:
        "logs/statistics/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        coding=config["coding"],
    script:
        "../../scripts/statistics.py"


rule recognition:
    """Leave-one-take-out recognition of the actor's expressions from their coordinates."""
    input:
        coordinates="results/{actor}/coordinates.h5",
        code=package_code("coding", "report"),
    output:
        table="results/{actor}/recognition.csv",
        figure=report(
            "results/{actor}/figures/confusion.png",
            caption="../report/confusion.rst",
            category="Expression coding",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "recognition"},
        ),
    log:
        "logs/recognition/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../../scripts/recognition.py"
