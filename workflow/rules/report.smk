rule plot_modes:
    """The first mode shapes coloured by their signed normal displacement, and frequency against mode number."""
    input:
        modes="results/{actor}/modes.h5",
        code=package_code("plot_modes"),
    output:
        shapes=report(
            "results/{actor}/figures/mode_shapes.png",
            caption="../report/mode_shapes.rst",
            category="Modal basis",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "mode shapes"},
        ),
        frequencies=report(
            "results/{actor}/figures/frequencies.png",
            caption="../report/frequencies.rst",
            category="Modal basis",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "frequencies"},
        ),
    log:
        "logs/plot_modes/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../../scripts/plot_modes.py"


rule accuracy_table:
    """The accuracy table against the phantom's truth as a page the report shows (it offers a CSV for download only)."""
    input:
        table="results/{actor}/accuracy.csv",
        code=package_code("accuracy_table"),
    output:
        page=report(
            "results/{actor}/accuracy.html",
            caption="../report/accuracy.rst",
            category="Measurement accuracy",
            subcategory="{actor}",
            labels={"actor": "{actor}", "table": "accuracy"},
        ),
    log:
        "logs/accuracy_table/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../../scripts/accuracy_table.py"
