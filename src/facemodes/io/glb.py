"""glTF 2.0 binary files (.glb): the avatar's mesh, texture and morph targets (what it holds: docs/avatar-files.md,
built by facemodes.report.gltf.glb_bytes). The container is a 12-byte header, a JSON chunk and one binary chunk."""

from __future__ import annotations

import json
import struct

from .atomic import replacing
from .format import Description, Format

GLB_MAGIC, GLB_VERSION = 0x46546C67, 2


def pack_glb(gltf: dict, blob: bytes) -> bytes:
    """The .glb of a glTF document and its one binary buffer, each chunk padded to 4 bytes (JSON with spaces).

    Packed here rather than by pygltflib, whose file the Khronos validator passes just as well but which drops
    empty values from `extras`, adds every default-valued key and takes longer (tests/test_library_writers.py
    validates this one)."""
    header = json.dumps(gltf, separators=(",", ":")).encode()
    header += b" " * (-len(header) % 4)
    blob = bytes(blob) + b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(header) + 8 + len(blob)
    return (struct.pack("<III", GLB_MAGIC, GLB_VERSION, total) + struct.pack("<I4s", len(header), b"JSON") + header
            + struct.pack("<I4s", len(blob), b"BIN\0") + blob)


def write_glb(path, data: bytes) -> None:
    """A .glb's bytes (pack_glb's) written atomically."""
    with replacing(path) as tmp:
        tmp.write_bytes(data)


def unpack_glb(data: bytes, name="the .glb") -> tuple[dict, bytes]:
    """The JSON and the binary chunk of a .glb's bytes, checked for the glTF 2.0 binary header."""
    if len(data) < 20:
        raise ValueError(f"{name}: {len(data)} bytes, too short for a glTF binary")
    magic, version, total = struct.unpack_from("<III", data, 0)
    if magic != GLB_MAGIC or version != GLB_VERSION or total != len(data):
        raise ValueError(f"{name}: not a glTF 2.0 binary file of {len(data)} bytes")
    length, kind = struct.unpack_from("<I4s", data, 12)
    if kind != b"JSON":
        raise ValueError(f"{name}: the first chunk is not JSON")
    gltf = json.loads(data[20:20 + length])
    offset = 20 + length
    blob = b""
    if offset < len(data):
        blob_length, kind = struct.unpack_from("<I4s", data, offset)
        blob = data[offset + 8: offset + 8 + blob_length]
    return gltf, blob


def read_glb(path) -> tuple[dict, bytes]:
    """The JSON and the binary chunk of a .glb file."""
    try:
        data = open(path, "rb").read()
    except OSError as exc:
        raise ValueError(f"{path}: not readable ({exc.strerror or exc})") from None
    return unpack_glb(data, path)


# ---------------------------------------------------------------- what `facemodes info` says of them


def glb_summary(gltf: dict, blob: bytes) -> list[str]:
    """What an avatar's .glb holds: its mesh, morph targets, animations and texture."""
    primitive = gltf["meshes"][0]["primitives"][0]
    accessors = gltf["accessors"]
    names = gltf["meshes"][0].get("extras", {}).get("targetNames", [])
    animations = [a.get("name", "") for a in gltf.get("animations", [])]
    facts = gltf.get("extras", {}).get("facemodes", {})
    lines = [f"{accessors[primitive['attributes']['POSITION']]['count']} vertices, "
             f"{accessors[primitive['indices']]['count'] // 3} triangles, {len(primitive.get('targets', []))} morph "
             f"targets ({', '.join(names)})",
             f"animations: {', '.join(animations) or 'none'}; {len(gltf.get('images', []))} texture image(s), "
             f"{len(blob)} bytes of binary data"]
    sequence = facts.get("sequence")
    if isinstance(sequence, dict) and len(sequence.get("time_s", [])) >= 2:  # a replay's (report.replay)
        t = sequence["time_s"]
        lines.append(f"sequence {sequence.get('take', '?')}: {len(t)} frames from {t[0]:.3f} s to {t[-1]:.3f} s"
                     + (", each frame's expression named" if "expression" in sequence else ""))
    if facts.get("units"):
        lines.append(f"units: {facts['units']}")
    return lines


def _describe_glb(path) -> Description:
    gltf, blob = read_glb(path)
    return glb_summary(gltf, blob), {"generator": gltf.get("asset", {}).get("generator", ""),
                                     "gltf_version": gltf.get("asset", {}).get("version", "")}


FORMATS = (Format("glb", "avatar (glTF 2.0 binary)", _describe_glb, suffixes=(".glb",)),)
