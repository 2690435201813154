"""Mesh files sent to meshcat with their own materials: Collada with its textures, OBJ with its MTL.

A link's colour comes, in this order, from the mesh file's own materials (a Collada file's
effects, an OBJ file's MTL library, and the images they map), from the URDF's
``<material><color>``, or else from Pinocchio's default grey (0.9, 0.9, 0.9). Only the first
case is handled here: such a file is sent whole as a meshcat ``_meshfile_object``, which the
viewer parses with three.js's Collada or OBJ/MTL loader. Every image the file names is embedded
as a ``data:`` URI in the object's ``resources`` (the viewer's loaders look their URLs up there),
so an exported page needs no other file. Meshes without materials of their own (STL files, OBJ
files without an MTL library, Collada files without effects) are left to Pinocchio, which sends
their triangles in the URDF's colour.
"""

from __future__ import annotations

import base64
import mimetypes
import re
import uuid
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

from lxml import etree

from pdpso.exceptions import URDFError

#: MTL statements that name an image: the file name is the statement's last word.
_MTL_MAPS = ("map_ka", "map_kd", "map_ks", "map_ke", "map_ns", "map_d", "map_bump", "bump", "disp")
_MTLLIB = re.compile(r"^\s*mtllib\s+(.+?)\s*$", re.M)


class MeshFile:
    """A meshcat ``set_object`` command for a mesh file drawn with its own materials.

    Attributes:
        path: the meshcat node (``meshcat.path.Path``) the object goes to; set before sending.
        uuid: the three.js object id.
        mesh_format: ``"dae"`` or ``"obj"``.
        data: the mesh file's text.
        resources: image URL as the file writes it -> ``data:`` URI of the image.
        mtl_library: an OBJ file's material libraries, concatenated; None for Collada.
    """

    def __init__(
        self,
        mesh_format: str,
        data: str,
        resources: dict[str, str],
        mtl_library: str | None = None,
    ) -> None:
        self.path: Any = None
        self.uuid = str(uuid.uuid4())
        self.mesh_format = mesh_format
        self.data = data
        self.resources = resources
        self.mtl_library = mtl_library

    def lower(self) -> dict[str, Any]:
        """The command as meshcat's viewer reads it (what ``ViewerWindow.send`` packs)."""
        obj: dict[str, Any] = {
            "uuid": self.uuid,
            "type": "_meshfile_object",
            "format": self.mesh_format,
            "data": self.data,
            "resources": self.resources,
            # the file's own units; Pinocchio's transforms carry the URDF's mesh scale
            "matrix": [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0],
        }
        if self.mtl_library is not None:
            obj["mtl_library"] = self.mtl_library
        return {
            "type": "set_object",
            "path": self.path.lower() if self.path is not None else "",
            "object": {
                "metadata": {"version": 4.5, "type": "Object"},
                "geometries": [],
                "materials": [],
                "object": obj,
            },
        }


def mesh_file(path: str | Path) -> MeshFile | None:
    """The mesh file at ``path`` with its own materials, or None if it has none to show.

    Args:
        path: a ``.dae`` or ``.obj`` file (any other kind has no materials: None).

    Raises:
        URDFError: the file cannot be read or parsed, or an image it names is missing (the
            message names the mesh and the image).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".dae", ".obj"):
        return None
    text = _read_text(path, path)
    if suffix == ".dae":
        return _collada(path, text)
    return _wavefront(path, text)


def _collada(path: Path, text: str) -> MeshFile | None:
    try:
        root = etree.fromstring(text.encode("utf-8"), etree.XMLParser(huge_tree=True))
    except etree.XMLSyntaxError as e:
        raise URDFError(path, f"not a readable Collada file: {e}") from e
    if next(root.iter("{*}effect"), None) is None:
        return None  # three.js would draw it in its default material: the URDF's colour is better
    if len(_vertex_attributes(root)) > 1:
        # meshcat merges a file's triangles into one geometry, which fails (and leaves the link
        # out) when some carry normals or texture coordinates and others do not
        return None
    images = []
    for image in root.iter("{*}image"):
        source = image.find("{*}init_from")
        if source is not None and source.find("{*}ref") is not None:  # Collada 1.5
            source = source.find("{*}ref")
        if source is not None and source.text and source.text.strip():
            images.append(source.text.strip())
    return MeshFile("dae", text, _images(path, images))


_SURFACES = ("triangles", "polylist", "polygons", "trifans", "tristrips")


def _vertex_attributes(root: Any) -> set[frozenset[str]]:
    """The distinct sets of vertex inputs (POSITION, NORMAL, TEXCOORD, ...) of the surfaces."""
    vertices = {
        v.get("id"): {i.get("semantic") for i in v.iter("{*}input")}
        for v in root.iter("{*}vertices")
    }
    found = set()
    for mesh in root.iter("{*}mesh"):
        for primitive in mesh:
            if etree.QName(primitive).localname not in _SURFACES:
                continue  # lines are drawn apart, not merged
            inputs: set[str] = set()
            for node in primitive.findall("{*}input"):
                semantic, index = node.get("semantic"), node.get("set") or "0"
                if semantic == "VERTEX":
                    inputs |= vertices.get((node.get("source") or "").lstrip("#"), set())
                else:
                    inputs.add(semantic if index in ("", "0") else f"{semantic}{index}")
            found.add(frozenset(inputs))
    return found


def _wavefront(path: Path, text: str) -> MeshFile | None:
    libraries = []
    for line in _MTLLIB.findall(text):
        for name in line.split():
            mtl = path.parent / name
            if mtl.is_file():
                libraries.append(_read_text(mtl, path))
    if not libraries:  # no material library (or a missing one): the URDF's colour
        return None
    mtl_library = "\n".join(libraries)
    images = []
    for line in mtl_library.splitlines():
        words = line.split()
        if len(words) >= 2 and words[0].lower() in _MTL_MAPS:
            images.append(words[-1])  # options such as -s 1 1 1 come before the file name
    return MeshFile("obj", text, _images(path, images), mtl_library)


def _images(mesh: Path, urls: list[str]) -> dict[str, str]:
    """URL (as the mesh file writes it) -> ``data:`` URI, for images beside or below the mesh."""
    out = {}
    for url in urls:
        if url in out or url.startswith("data:"):
            continue
        parsed = urlparse(url)
        name = unquote(parsed.path) if parsed.scheme == "file" else unquote(url)
        file = Path(name) if Path(name).is_absolute() else mesh.parent / name
        if not file.is_file():
            raise URDFError(mesh, f"the image {url!r} it uses is missing (looked for {file})")
        mime = mimetypes.guess_type(file.name)[0] or "application/octet-stream"
        try:
            data = base64.b64encode(file.read_bytes()).decode("ascii")
        except OSError as e:
            raise URDFError(mesh, f"cannot read the image {file}: {e.strerror}") from e
        out[url] = f"data:{mime};base64,{data}"
    return out


def _read_text(file: Path, mesh: Path) -> str:
    try:
        # Mesh exporters write UTF-8 (or ASCII); a stray byte must not stop the drawing.
        return file.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise URDFError(mesh, f"cannot read {file}: {e.strerror}") from e
