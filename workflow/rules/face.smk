rule face:
    """The embedded default: a procedural face per actor, meshed for the FE model."""
    input:
        code=package_code("face", "mesh"),
    output:
        mesh="resources/faces/{actor}.ply",
    log:
        "logs/face/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    resources:
        mem_mb=500,
        runtime=5,
    params:
        nodes=config["face"]["nodes"],
        seed=actor_seed,
    script:
        "../../scripts/face.py"
