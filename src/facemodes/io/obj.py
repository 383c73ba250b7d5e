"""The avatar's textured surfaces, avatar/EXPRESSION.obj with EXPRESSION.mtl beside it (Wavefront OBJ and its
material): vertices (mm), texture coordinates into texture.png, triangles; docs/avatar-files.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import replacing_all
from .format import Description, Format

FIRST_LINE = "# facemodes avatar, mm"


def write_textured_obj(path, vertices, faces, uv, texture_file) -> None:
    """OBJ + MTL beside it (path.mtl) that maps the texture `texture_file` (a PNG in the same folder, written once
    for all of an actor's expressions), so the avatar looks like the actor. The two files are one set (atomic)."""
    path = Path(path)
    mtl_path = path.with_suffix(".mtl")
    lines = [f"{FIRST_LINE}\nmtllib {mtl_path.name}\nusemtl skin"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in np.asarray(faces) + 1]
    with replacing_all(mtl_path, path) as (mtl_tmp, obj_tmp):
        mtl_tmp.write_text(f"newmtl skin\nKa 1 1 1\nKd 1 1 1\nmap_Kd {Path(texture_file).name}\n")
        obj_tmp.write_text("\n".join(lines) + "\n")


def read_textured_obj(path) -> dict:
    """What write_textured_obj wrote: vertices (n, 3), uv (n, 2), faces (m, 3) 0-based, and the texture's file name
    (from the MTL beside it; None when it is missing)."""
    path = Path(path)
    v, vt, f = [], [], []
    for line in path.read_text().splitlines():
        words = line.split()
        if words[:1] == ["v"]:
            v.append([float(x) for x in words[1:4]])
        elif words[:1] == ["vt"]:
            vt.append([float(x) for x in words[1:3]])
        elif words[:1] == ["f"]:
            f.append([int(w.split("/")[0]) - 1 for w in words[1:4]])
    mtl = path.with_suffix(".mtl")
    texture = None
    if mtl.is_file():
        texture = next((line.split(None, 1)[1].strip() for line in mtl.read_text().splitlines()
                        if line.startswith("map_Kd ")), None)
    return {"vertices": np.array(v, float).reshape(-1, 3), "uv": np.array(vt, float).reshape(-1, 2),
            "faces": np.array(f, np.int64).reshape(-1, 3), "texture": texture}


# ---------------------------------------------------------------- what `facemodes info` says of them


def _is_textured_obj(path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline().startswith(FIRST_LINE)


def _describe_obj(path) -> Description:
    obj = read_textured_obj(path)
    material = Path(path).with_suffix(".mtl").name
    return [f"{len(obj['vertices'])} vertices, {len(obj['faces'])} triangles (mm), {len(obj['uv'])} texture "
            f"coordinates", f"material {material}: texture {obj['texture'] or 'missing'}"], {}


def _is_material(path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline().startswith("newmtl ")


def _describe_material(path) -> Description:
    lines = Path(path).read_text().splitlines()
    texture = next((line.split(None, 1)[1] for line in lines if line.startswith("map_Kd ")), "none")
    return [f"material {lines[0].split(None, 1)[1]}, texture {texture}"], {}


FORMATS = (Format("textured-obj", "avatar surface, textured (OBJ)", _describe_obj, suffixes=(".obj",),
                  test=_is_textured_obj),
           Format("obj-material", "material of a textured OBJ (MTL)", _describe_material, suffixes=(".mtl",),
                  test=_is_material))
