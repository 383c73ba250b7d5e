rule synthesis:
    """Each mean expression rebuilt from the actor's semantic coordinates on its FE mesh: PLY, textured OBJ
    (texture from the neutral left image), a neutral-to-expression animation (XDMF series and GIF), front views,
    the avatar as glTF 2.0 binary (one morph target per expression) with a self-contained HTML viewer, and the
    figures (the avatar; measured against synthesised fields).
    """
    input:
        unpack(neutral_images),
        modes="results/{actor}/modes.h5",
        semantic="results/{actor}/semantic.h5",
        displacements="results/{actor}/displacements.h5",
        rig="results/rig.json",
        code=package_code("synthesis"),
    output:
        avatar=directory("results/{actor}/avatar"),
        glb="results/{actor}/avatar.glb",
        viewer="results/{actor}/avatar.html",
        figure=report(
            "results/{actor}/figures/avatar.png",
            caption="../report/avatar.rst",
            category="Avatar",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "avatar"},
        ),
        fields=report(
            "results/{actor}/figures/avatar_fields.png",
            caption="../report/avatar_fields.rst",
            category="Avatar",
            subcategory="{actor}",
            labels={"actor": "{actor}", "figure": "measured against synthesised"},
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
