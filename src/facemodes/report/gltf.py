"""The avatar as glTF 2.0 binary (.glb): the neutral FE surface with its texture, one morph target per principal
expression (the first semantic modes), the expression weights being the semantic coordinates. Layout:
docs/avatar-files.md. Built with numpy and the standard library; the file (a JSON chunk and one binary buffer) is
facemodes.io.glb's."""

from __future__ import annotations

import cv2
import numpy as np

from ..io.glb import pack_glb
from ..io.mesh import vertex_normals

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UNSIGNED_SHORT, UNSIGNED_INT = 5126, 5123, 5125


def _crop_texture(image, uv, margin_px: int = 8):
    """The part of the image the face covers (a smaller file), and the UVs remapped into it (glTF's v runs down)."""
    h, w = image.shape[:2]
    px = np.column_stack([uv[:, 0] * w, (1 - uv[:, 1]) * h])  # pixel-edge coordinates, origin top left
    x0, y0 = np.maximum(np.floor(px.min(axis=0)).astype(int) - margin_px, 0)
    x1, y1 = np.minimum(np.ceil(px.max(axis=0)).astype(int) + margin_px, [w, h])
    crop = image[y0:y1, x0:x1]
    return crop, np.column_stack([(px[:, 0] - x0) / (x1 - x0), (px[:, 1] - y0) / (y1 - y0)])


def glb_bytes(vertices, faces, uv, texture_image, targets, target_names, expressions: dict, extras=None,
              sequence=None) -> bytes:
    """The .glb of an avatar.

    vertices (n, 3) mm and targets (E, n, 3) mm per unit weight, in the measurement's frame (the left camera's:
    x right, y down, z forward); uv (n, 2) as in the OBJ (v upward); texture_image the neutral's image (grey or
    BGR); expressions: name -> weights (E,), each expression's semantic coordinates (the glTF animation of that
    name runs from the neutral to it). With `sequence` (name, time_s (F,), weights (F, E), facts): one more
    animation of that name, the weights keyed at the frames' times (s, linear between frames), and the facts in
    extras.facemodes.sequence. The node's transform turns millimetres into glTF's metres, y up, the face toward +z,
    centred on the origin."""
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    targets = np.asarray(targets, float)
    n, E = len(vertices), len(targets)
    if targets.shape[1:] != vertices.shape or len(target_names) != E:
        raise ValueError(f"{E} morph targets of shape {targets.shape[1:]} and {len(target_names)} names for "
                         f"{n} vertices")
    crop, uv_gltf = _crop_texture(texture_image, np.asarray(uv, float))
    ok, png = cv2.imencode(".png", crop)
    if not ok:
        raise ValueError("the texture could not be encoded as PNG")

    blob, views, accessors = bytearray(), [], []

    def view(data: bytes, target=None) -> int:
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)} | (
            {"target": target} if target else {}))
        blob.extend(data)
        return len(views) - 1

    def accessor(array, kind, target=ARRAY_BUFFER, bounds=False, component=FLOAT) -> int:
        dtype = {FLOAT: "<f4", UNSIGNED_SHORT: "<u2", UNSIGNED_INT: "<u4"}[component]
        array = np.ascontiguousarray(array, dtype)
        item = {"bufferView": view(array.tobytes(), target), "componentType": component,
                "count": len(array), "type": kind}
        if bounds:  # glTF requires them for POSITION (targets too) and animation inputs
            flat = array.reshape(len(array), -1).astype(float)
            item["min"], item["max"] = flat.min(axis=0).tolist(), flat.max(axis=0).tolist()
        accessors.append(item)
        return len(accessors) - 1

    normals = vertex_normals(vertices, faces)
    attributes = {"POSITION": accessor(vertices, "VEC3", bounds=True), "NORMAL": accessor(normals, "VEC3"),
                  "TEXCOORD_0": accessor(uv_gltf, "VEC2")}
    index_type = UNSIGNED_SHORT if n < 65536 else UNSIGNED_INT
    indices = accessor(faces.ravel(), "SCALAR", ELEMENT_ARRAY_BUFFER, component=index_type)
    weights = np.array([expressions[name] for name in expressions], float).reshape(len(expressions), E)
    if sequence is not None:
        sequence_name, sequence_time, sequence_weights, sequence_facts = sequence
        sequence_time = np.asarray(sequence_time, float)
        sequence_weights = np.asarray(sequence_weights, float).reshape(len(sequence_time), E)
        if sequence_name in expressions:
            raise ValueError(f"the sequence {sequence_name!r} has the name of an expression's animation")
        if len(sequence_time) < 2 or np.any(np.diff(sequence_time) <= 0):
            raise ValueError(f"the sequence's {len(sequence_time)} frame times do not increase")
    morphs = []
    for i in range(E):
        # Normal deltas linearised at the largest weight any expression gives this target, so that viewers that
        # take normals from the file (three.js, Blender) shade the expression, not the neutral.
        keyed = weights if sequence is None else np.vstack([weights, sequence_weights])
        scale = float(np.abs(keyed[:, i]).max()) if len(keyed) else 0.0
        dn = (vertex_normals(vertices + scale * targets[i], faces) - normals) / scale if scale > 0 else 0 * normals
        morphs.append({"POSITION": accessor(targets[i], "VEC3", bounds=True), "NORMAL": accessor(dn, "VEC3")})
    image_view = view(png.tobytes())
    animations = []
    if expressions:
        times = accessor(np.array([0.0, 1.0]), "SCALAR", target=None, bounds=True)
        for e, name in enumerate(expressions):
            output = accessor(np.concatenate([np.zeros(E), weights[e]]), "SCALAR", target=None)
            animations.append({"name": name, "samplers": [{"input": times, "output": output,
                                                           "interpolation": "LINEAR"}],
                               "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]})
    if sequence is not None:
        # glTF keys a weights animation by time and frame in one flat output: F frames x E weights.
        times = accessor(sequence_time - sequence_time[0], "SCALAR", target=None, bounds=True)
        output = accessor(sequence_weights.ravel(), "SCALAR", target=None)
        animations.append({"name": sequence_name, "samplers": [{"input": times, "output": output,
                                                                "interpolation": "LINEAR"}],
                           "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]})
        extras = {**(extras or {}), "sequence": sequence_facts}
    s = 1e-3  # mm -> m
    centre = vertices.mean(axis=0)
    gltf = {
        "asset": {"version": "2.0", "generator": "facemodes"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        # 180 degrees about x: the camera frame's y down, z forward become glTF's y up, z toward the viewer.
        "nodes": [{"name": "avatar", "mesh": 0, "rotation": [1.0, 0.0, 0.0, 0.0], "scale": [s, s, s],
                   "translation": [-s * centre[0], s * centre[1], s * centre[2]]}],
        "meshes": [{"name": "avatar", "primitives": [{"attributes": attributes, "indices": indices, "material": 0,
                                                      "mode": 4, "targets": morphs}],
                    "weights": [0.0] * E, "extras": {"targetNames": list(target_names)}}],
        "materials": [{"name": "skin", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                                                 "metallicFactor": 0.0, "roughnessFactor": 1.0},
                       "doubleSided": True}],
        "textures": [{"sampler": 0, "source": 0}],
        "samplers": [{"magFilter": 9729, "minFilter": 9729, "wrapS": 33071, "wrapT": 33071}],
        "images": [{"name": "neutral", "bufferView": image_view, "mimeType": "image/png"}],
        "animations": animations,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob) + (-len(blob) % 4)}],
        "extras": {"facemodes": {"expressions": {k: [float(x) for x in w] for k, w in zip(expressions, weights)},
                                 "units": "mesh and morph targets in mm (the node scales to m), in the "
                                          "measurement's frame; weights are semantic coordinates, mm sqrt(t)",
                                 **(extras or {})}},
    }
    if not animations:
        del gltf["animations"]
    return pack_glb(gltf, blob)
