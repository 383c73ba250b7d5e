# The population route (docs/population.md): one template registered onto every actor, their takes carried onto
# it, and the population's face with all their takes; the modes, statistics and figures rules then read
# results/population/ as they read an actor's folder.


rule template:
    """The template: the face model's generic neutral, or registration.template, its openings closed, remeshed as
    a measured face."""
    input:
        source=TEMPLATE_SOURCE,
        code=package_code("template"),
    output:
        mesh="results/population/template.ply",
        report="results/population/template.repair.json",
        view="results/population/template.vtu",
    log:
        "logs/template.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        repair=config["repair"],
        source=config["registration"]["template"],
    script:
        "../../scripts/template.py"


rule register:
    """The template registered onto the actor's FE surface: similarity alignment, the face model's shape, then
    non-rigid ICP; each template node's corresponding point on the actor, and the registered template.
    """
    input:
        template="results/population/template.ply",
        mesh="results/{actor}/face.ply",
        code=package_code("register"),
    output:
        correspondence="results/{actor}/registration.h5",
        surface="results/{actor}/registration.ply",
    log:
        "logs/register/{actor}.log",
    benchmark:
        "benchmarks/register/{actor}.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    params:
        registration=config["registration"],
    script:
        "../../scripts/register.py"


rule plot_registration:
    """The registered template, front view, by its distance to the actor's measured surface."""
    input:
        correspondence="results/{actor}/registration.h5",
        code=package_code("plot_registration"),
    output:
        figure=report(
            "results/{actor}/figures/registration.png",
            caption="../report/registration.rst",
            category="Population",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "registration"},
        ),
    log:
        "logs/plot_registration/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../../scripts/plot_registration.py"


rule carry:
    """The actor's takes carried onto the template's nodes, named ACTOR/expression/take."""
    input:
        correspondence="results/{actor}/registration.h5",
        mesh="results/{actor}/face.ply",
        displacements="results/{actor}/displacements.h5",
        code=package_code("carry"),
    output:
        displacements="results/{actor}/on_template.h5",
    log:
        "logs/carry/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../../scripts/carry.py"


rule population_face:
    """The population's face: the mean of the registered actors, in the template's frame."""
    input:
        template="results/population/template.ply",
        correspondences=expand("results/{actor}/registration.h5", actor=ACTORS),
        code=package_code("population_face"),
    output:
        mesh="results/population/face.ply",
        report="results/population/face.repair.json",
        view="results/population/face.vtu",
    log:
        "logs/population_face.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../../scripts/population_face.py"


rule population_takes:
    """Every actor's takes on the population's face, named ACTOR/expression/take."""
    input:
        template="results/population/template.ply",
        mesh="results/population/face.ply",
        takes=expand("results/{actor}/on_template.h5", actor=ACTORS),
        code=package_code("population_takes"),
    output:
        displacements="results/population/displacements.h5",
    log:
        "logs/population_takes.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    script:
        "../../scripts/population_takes.py"


rule population_coordinates:
    """Every take of every actor in the population's basis: one file, one row per take, and its table."""
    input:
        modes="results/population/modes.h5",
        displacements="results/population/displacements.h5",
        code=package_code("population_coordinates"),
    output:
        coordinates="results/population/coordinates.h5",
        table="results/population/coordinates.csv",
    log:
        "logs/population_coordinates.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    params:
        coding=config["coding"],
    script:
        "../../scripts/population_coordinates.py"


rule population_recognition:
    """Leave one actor out: each actor's expressions recognised from the others'; how much of each expression's
    spread is the person (between actors) and how much the take (within)."""
    input:
        coordinates="results/population/coordinates.h5",
        code=package_code("population_recognition"),
    output:
        table="results/population/recognition.csv",
        spread="results/population/spread.csv",
        figure=report(
            "results/population/figures/confusion.png",
            caption="../report/population_confusion.rst",
            category="Population",
            labels={"figure": "leave one actor out"},
        ),
        spread_figure=report(
            "results/population/figures/spread.png",
            caption="../report/spread.rst",
            category="Population",
            labels={"figure": "the person's share"},
        ),
    log:
        "logs/population_recognition.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../../scripts/population_recognition.py"


# The population's folder holds what an actor's does, made by the rules above, not by the measurement's.
ruleorder: population_face > repair
ruleorder: population_takes > gather_displacements
ruleorder: population_coordinates > gather_coordinates
