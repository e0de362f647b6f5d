"""Light copies of a URDF's visual meshes, so that PyBullet's CPU renderer draws the robot fast.

PyBullet's TinyRenderer rasterizes every triangle of every visual mesh for each image, and CAD
exports carry far more triangles than a 128 px camera can show: the SO-101's meshes made each
image about twenty times as slow as the AIRBOT template's (docs/your-own-robot.md), and so
collecting and evaluating. `simplify_visual_meshes` merges the vertices of each heavy visual mesh
(STL, OBJ or COLLADA) on a grid (vertex clustering), writes `<mesh>_render.obj` beside it and points the
`<visual>` at it. Collision meshes, and the model Pinocchio reads, are unchanged.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uniact_adapt.config import write_text_atomic
from uniact_adapt.robot.mesh_files import obj_text, read_triangles
from uniact_adapt.robot.urdf_import import point_meshes_at_derived

RENDER_SUFFIX = "_render.obj"
# Meshes with more triangles than this are simplified on the finest of these grids (cells along
# the bounding box's diagonal) that leaves at most this many, or else on the coarsest.
MAX_TRIANGLES = 1500
GRID_DIVISIONS = (256, 192, 128, 96, 64, 48, 32, 24, 16)


def cluster_vertices(triangles: np.ndarray, divisions: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of the (N, 3, 3) `triangles` with the corners in each cell of a grid
    (`divisions` cells along the bounding box's diagonal) merged into their mean; triangles that
    collapse, and repeats of a triangle, are dropped."""
    corners = triangles.reshape(-1, 3)
    low = corners.min(axis=0)
    cell = max(float(np.linalg.norm(corners.max(axis=0) - low)) / divisions, 1e-9)
    _, cluster = np.unique(_row_keys(np.floor((corners - low) / cell).astype(np.int64)), return_inverse=True)
    cluster = cluster.reshape(-1)
    counts = np.bincount(cluster)
    vertices = np.stack([np.bincount(cluster, weights=corners[:, k]) / counts for k in range(3)], axis=1)
    faces = cluster.reshape(-1, 3)
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    _, first = np.unique(_row_keys(np.sort(faces, axis=1)), return_index=True)
    return vertices, faces[np.sort(first)]


def _row_keys(rows: np.ndarray) -> np.ndarray:
    """One int64 per row of non-negative ints, ordered as the rows are lexicographically (a 1-D
    np.unique is many times faster than one over rows)."""
    base = int(rows.max()) + 1
    return (rows[:, 0] * base + rows[:, 1]) * base + rows[:, 2]


def simplified_mesh(mesh: Path) -> Path | None:
    """Write a light copy of `mesh` beside it and return its path; None when the mesh is light
    already or its format cannot be read here."""
    triangles = read_triangles(mesh)
    if triangles is None or len(triangles) <= MAX_TRIANGLES:
        return None
    for divisions in GRID_DIVISIONS:
        vertices, faces = cluster_vertices(triangles, divisions)
        if len(faces) <= MAX_TRIANGLES:
            break
    out = mesh.with_name(mesh.stem + RENDER_SUFFIX)
    write_text_atomic(out, obj_text(vertices, faces))
    return out


def simplify_visual_meshes(urdf_path: Path) -> list[str]:
    """Point the heavy visual meshes of the URDF at `urdf_path` (a workspace copy, rewritten in
    place) at light copies; returns the meshes simplified, as the URDF names them."""
    return point_meshes_at_derived(urdf_path, lambda robot: robot.findall("link/visual/geometry/mesh"), simplified_mesh, RENDER_SUFFIX)
