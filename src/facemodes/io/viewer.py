"""The avatar's viewer page, avatar.html: a self-contained HTML page with the avatar's .glb embedded as base64 in a
<script id="glb"> element (what the page shows and how: facemodes.report.viewer; docs/avatar-files.md)."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

from .atomic import replacing
from .format import Description, Format

GLB_ELEMENT = '<script id="glb" type="application/octet-stream">'  # then the .glb in base64, then </script>
def write_viewer_page(path, page: str) -> None:
    """The page's text (facemodes.report.viewer.viewer_html), UTF-8; atomic."""
    if GLB_ELEMENT not in page:
        raise ValueError(f"{path}: the page has no {GLB_ELEMENT} element to hold the .glb")
    with replacing(path) as tmp:
        tmp.write_text(page, encoding="utf-8")


def read_viewer_page(path) -> tuple[str, bytes]:
    """(title, the embedded .glb's bytes) of a viewer page."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable HTML page ({exc})") from None
    start = text.find(GLB_ELEMENT)
    end = text.find("</script>", start)
    if start < 0 or end < 0:
        raise ValueError(f"{path}: no {GLB_ELEMENT} element: not a facemodes viewer page")
    title = re.search(r"<title>(.*?)</title>", text, re.S)
    try:
        glb = base64.b64decode(text[start + len(GLB_ELEMENT):end].strip(), validate=True)
    except ValueError as exc:
        raise ValueError(f"{path}: the embedded .glb is not base64 ({exc})") from None
    return html.unescape(title.group(1)) if title else "", glb


# ---------------------------------------------------------------- what `facemodes info` says of it


def _is_viewer_page(path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as f:
        return GLB_ELEMENT in f.read()


def _describe_viewer_page(path) -> Description:
    from .glb import glb_summary, unpack_glb

    title, glb = read_viewer_page(path)
    gltf, blob = unpack_glb(glb, f"{path}'s embedded .glb")
    return [f"title {title!r}; a self-contained page (no network) with one slider per morph target",
            f"the embedded .glb ({len(glb)} bytes): " + glb_summary(gltf, blob)[0]], {}


FORMATS = (Format("viewer-page", "avatar viewer page (HTML)", _describe_viewer_page, suffixes=(".html", ".htm"),
                  test=_is_viewer_page),)
