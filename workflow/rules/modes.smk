rule modes:
    """The natural modal basis of the actor's neutral face (scipy reference solver, or ccx by config)."""
    input:
        mesh="results/{actor}/face.ply",
        code=package_code(
            "fem", "shell", "eigen", "calculix", "modes_file", "mesh", "config"
        ),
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
    """The same shell model as a CalculiX deck, whichever solver ran, to rerun in ccx or CGX elsewhere."""
    input:
        mesh="results/{actor}/face.ply",
        code=package_code("calculix", "fem", "mesh", "config"),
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
