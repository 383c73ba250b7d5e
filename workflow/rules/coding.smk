rule project:
    """One take's coordinates in its actor's modal basis."""
    input:
        modes="results/{actor}/modes.h5",
        displacement="results/{actor}/takes/{expression}/{take}/displacement.h5",
        code=package_code("project"),
    output:
        coordinates="results/{actor}/takes/{expression}/{take}/coordinates.h5",
    log:
        "logs/project/{actor}/{expression}/{take}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    params:
        coding=config["coding"],
    script:
        "../../scripts/project.py"


rule gather_coordinates:
    """The actor's takes' coordinates in one file, which statistics and recognition read, and as a table (one row
    per take: take, expression, residual, valid fraction, condition, coordinates).
    """
    input:
        takes=actor_take_files("coordinates.h5"),
        code=package_code("gather_coordinates"),
    output:
        coordinates="results/{actor}/coordinates.h5",
        table="results/{actor}/coordinates.csv",
    log:
        "logs/gather_coordinates/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../../scripts/gather_coordinates.py"


rule statistics:
    """Mean and spread of every coordinate per expression, the reliability of each expression; the semantic basis
    (the mean expressions first) and the error against the number of coordinates kept, natural and semantic.
    """
    input:
        modes="results/{actor}/modes.h5",
        displacements="results/{actor}/displacements.h5",
        coordinates="results/{actor}/coordinates.h5",
        code=package_code("statistics"),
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
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        coding=config["coding"],
        figures=config["report"],
    script:
        "../../scripts/statistics.py"


rule recognition:
    """Leave-one-take-out recognition of the actor's expressions from their coordinates."""
    input:
        coordinates="results/{actor}/coordinates.h5",
        code=package_code("recognition"),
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
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../../scripts/recognition.py"
