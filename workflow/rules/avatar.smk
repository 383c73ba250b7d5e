rule synthesis:
    """Each mean expression rebuilt from its coordinates on the actor's FE mesh: PLY, textured OBJ (texture from
    the neutral left image), a neutral-to-expression animation (XDMF series and GIF), and a picture.
    """
    input:
        unpack(neutral_images),
        modes="results/{actor}/modes.h5",
        statistics="results/{actor}/statistics.h5",
        rig="results/rig.json",
        code=package_code("avatar", "coding", "report", "reconstruct"),
    output:
        avatar=directory("results/{actor}/avatar"),
        figure=report(
            "results/{actor}/figures/avatar.png",
            caption="../report/avatar.rst",
            category="Avatar",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "avatar"},
        ),
    log:
        "logs/synthesis/{actor}.log",
    conda:
        "../../envs/facemodes.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../../scripts/synthesis.py"
