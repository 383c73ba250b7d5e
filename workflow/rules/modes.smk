rule modes:
    """The natural modal basis of the actor's neutral face (scipy reference solver, or ccx by config); softened
    along the actor's takes when modes.softening (or the fitted model) says so."""
    input:
        unpack(fitted_model),
        unpack(softening_takes),
        mesh="results/{actor}/face.ply",
        code=package_code("modes"),
    output:
        modes="results/{actor}/modes.h5",
        vtu="results/{actor}/modes.vtu",
    log:
        "logs/modes/{actor}.log",
    benchmark:
        "benchmarks/modes/{actor}.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 2
    resources:
        mem_mb=4000,
        runtime=30,
    params:
        # Declared so that changing any of them reruns this rule (and only what reads its output).
        modes=config["modes"],
        material=config["material"],
        thickness=config["thickness"],
    script:
        "../../scripts/modes.py"


rule calculix_deck:
    """The same shell model as a CalculiX deck, whichever solver ran, to rerun in ccx or CGX elsewhere (the plain
    shell: a softening along the takes is no material a deck can hold)."""
    input:
        unpack(fitted_model),
        mesh="results/{actor}/face.ply",
        code=package_code("calculix_deck"),
    output:
        deck="results/{actor}/calculix/{actor}.inp",
    log:
        "logs/calculix_deck/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        modes=config["modes"],
        material=config["material"],
        thickness=config["thickness"],
    script:
        "../../scripts/calculix_deck.py"


rule fit_model:
    """The actor's shell model (thickness, soft region, border) fitted to its takes, leave one expression out;
    only when modes.fit is true, and then modes uses it."""
    input:
        mesh="results/{actor}/face.ply",
        displacements="results/{actor}/displacements.h5",
        code=package_code("fit_model"),
    output:
        model="results/{actor}/model.yaml",
        figure=report(
            "results/{actor}/figures/model_fit.png",
            caption="../report/model_fit.rst",
            category="Modal basis",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "model fit"},
        ),
    log:
        "logs/fit_model/{actor}.log",
    benchmark:
        "benchmarks/fit_model/{actor}.tsv"
    conda:
        "../../envs/facemodes.yaml"
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    params:
        fit=config["fit"],
        modes=config["modes"],
        material=config["material"],
        thickness=config["thickness"],
    script:
        "../../scripts/fit_model.py"
