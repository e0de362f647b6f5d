"""Triangle meshes as URDFs reference them: read STL (binary or ASCII), OBJ and COLLADA; write OBJ.

Shared by the gripper's convex collision parts (collision_parts.py), the fixed jaw's face
(tcp_convention.py) and the light render meshes (render_meshes.py). COLLADA (.dae) is read for
its triangles only, with the scene's node transforms and `<unit meter>` applied as PyBullet
draws it; materials and textures are not read (URDF visuals carry their colour).
"""

from __future__ import annotations

import math
import re
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from uniact_adapt.config import write_text_atomic


def read_triangles(path: Path) -> np.ndarray | None:
    """(N, 3, 3) triangles of an STL (binary or ASCII), OBJ or COLLADA file; None for other formats."""
    suffix = path.suffix.lower()
    if suffix == ".stl":
        data = path.read_bytes()
        if data[:5] == b"solid" and b"facet" in data[:512]:
            numbers = re.findall(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
            return np.array(numbers, dtype=float).reshape(-1, 3, 3)
        count = struct.unpack("<I", data[80:84])[0]
        record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])
        return np.frombuffer(data[84 : 84 + record.itemsize * count], dtype=record)["vertices"].astype(float)
    if suffix == ".obj":
        vertices, triangles = [], []
        for line in path.read_text(errors="replace").splitlines():
            words = line.split()
            if words[:1] == ["v"]:
                vertices.append([float(v) for v in words[1:4]])
            elif words[:1] == ["f"]:
                corners = [int(word.split("/")[0]) for word in words[1:]]
                corners = [c - 1 if c > 0 else len(vertices) + c for c in corners]  # 1-based, or negative from the end
                triangles += [(corners[0], corners[k], corners[k + 1]) for k in range(1, len(corners) - 1)]
        return np.asarray(vertices, dtype=float)[np.asarray(triangles, dtype=int)] if triangles else None
    if suffix == ".dae":
        return _collada_triangles(path)
    return None


def _collada_triangles(path: Path) -> np.ndarray | None:
    """Triangles of a COLLADA file in metres; None when it has none (triangle strips and fans are
    not read). `<up_axis>` is ignored, as PyBullet ignores it (Baxter's Y_UP torso stands upright)."""
    root = ET.parse(path).getroot()
    namespace = root.tag[: root.tag.index("}") + 1] if root.tag.startswith("{") else ""

    def q(path: str) -> str:  # an ElementTree path in the file's namespace
        return "/".join(namespace + tag for tag in path.split("/"))

    unit = root.find(q("asset/unit"))
    metres = float(unit.get("meter", 1.0)) if unit is not None else 1.0
    geometries = {g.get("id"): _geometry_triangles(g, q) for g in root.iterfind(q("library_geometries/geometry"))}
    placed = []
    scenes = root.findall(q("library_visual_scenes/visual_scene"))
    if scenes:
        for node in scenes[0].findall(q("node")):
            placed += _node_triangles(node, np.eye(4), geometries, q)
    else:
        placed = [t for t in geometries.values() if t is not None]
    placed = [t for t in placed if t is not None and len(t)]
    return np.concatenate(placed) * metres if placed else None


def _node_triangles(node: ET.Element, parent: np.ndarray, geometries: dict, q) -> list[np.ndarray]:
    transform = parent.copy()
    for child in node:  # transform elements compose in document order
        tag, values = child.tag.split("}")[-1], [float(v) for v in (child.text or "").split()] if child.text else []
        step = np.eye(4)
        if tag == "matrix" and len(values) == 16:
            step = np.asarray(values).reshape(4, 4)
        elif tag == "translate" and len(values) == 3:
            step[:3, 3] = values
        elif tag == "scale" and len(values) == 3:
            step[:3, :3] = np.diag(values)
        elif tag == "rotate" and len(values) == 4:
            step[:3, :3] = _axis_angle(np.asarray(values[:3]), math.radians(values[3]))
        else:
            continue
        transform = transform @ step
    found = []
    for instance in node.findall(q("instance_geometry")):
        triangles = geometries.get(instance.get("url", "").lstrip("#"))
        if triangles is not None:
            found.append(triangles @ transform[:3, :3].T + transform[:3, 3])
    for child in node.findall(q("node")):
        found += _node_triangles(child, transform, geometries, q)
    return found


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis / (np.linalg.norm(axis) or 1.0)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _geometry_triangles(geometry: ET.Element, q) -> np.ndarray | None:
    mesh = geometry.find(q("mesh"))
    if mesh is None:
        return None
    sources = {}
    for source in mesh.findall(q("source")):
        array, accessor = source.find(q("float_array")), source.find(q("technique_common/accessor"))
        if array is not None and array.text:
            stride = int(accessor.get("stride", 3)) if accessor is not None else 3
            sources[source.get("id")] = np.asarray(array.text.split(), dtype=float).reshape(-1, stride)[:, :3]
    vertex_sources = {}
    for vertices in mesh.findall(q("vertices")):
        for put in vertices.findall(q("input")):
            if put.get("semantic") == "POSITION":
                vertex_sources[vertices.get("id")] = sources.get(put.get("source", "").lstrip("#"))
    found = []
    for kind in ("triangles", "polylist", "polygons"):
        for primitive in mesh.findall(q(kind)):
            inputs = primitive.findall(q("input"))
            vertex = next((i for i in inputs if i.get("semantic") == "VERTEX"), None)
            positions = vertex_sources.get(vertex.get("source", "").lstrip("#")) if vertex is not None else None
            if positions is None:
                continue
            width, offset = max(int(i.get("offset", 0)) for i in inputs) + 1, int(vertex.get("offset", 0))
            if kind == "polygons":
                polygons = [
                    np.asarray(p.text.split(), dtype=int).reshape(-1, width)[:, offset] for p in primitive.findall(q("p")) if p.text
                ]
            else:
                p_element = primitive.find(q("p"))
                if p_element is None or not p_element.text:
                    continue
                corners = np.asarray(p_element.text.split(), dtype=int).reshape(-1, width)[:, offset]
                if kind == "triangles":
                    found.append(positions[corners.reshape(-1, 3)])
                    continue
                counts = np.asarray(primitive.find(q("vcount")).text.split(), dtype=int)
                polygons = np.split(corners, np.cumsum(counts)[:-1])
            fans = [(poly[0], poly[k], poly[k + 1]) for poly in polygons for k in range(1, len(poly) - 1)]
            if fans:
                found.append(positions[np.asarray(fans, dtype=int)])
    return np.concatenate(found) if found else None


def obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    """An OBJ file's text for (V, 3) vertices and (F, 3) zero-based triangle indices."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices] + [f"f {a} {b} {c}" for a, b, c in faces + 1]
    return "\n".join(lines) + "\n"


def write_obj(triangles: np.ndarray, path: Path) -> None:
    """(N, 3, 3) triangles as an OBJ file, shared corners merged; written atomically."""
    vertices, index = np.unique(triangles.reshape(-1, 3), axis=0, return_inverse=True)
    write_text_atomic(Path(path), obj_text(vertices, index.reshape(-1, 3)))
