"""Meshes as URDFs reference them: COLLADA read as PyBullet draws it (node transforms, units), and
heavy visual meshes drawn from light copies with the same shape."""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from uniact_adapt.robot.mesh_files import read_triangles
from uniact_adapt.robot.render_meshes import MAX_TRIANGLES, RENDER_SUFFIX, simplify_visual_meshes

# A unit square as a polylist quad (two triangles) and one triangle, in millimetres, under a node
# that moves it 1000 mm along x; a camera node without geometry is ignored.
SQUARE_DAE = """<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="millimeter" meter="0.001"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="square-mesh"><mesh>
    <source id="pos"><float_array id="pos-array" count="15">0 0 0 10 0 0 10 10 0 0 10 0 5 5 10</float_array>
      <technique_common><accessor source="#pos-array" count="5" stride="3"/></technique_common></source>
    <source id="nrm"><float_array id="nrm-array" count="3">0 0 1</float_array>
      <technique_common><accessor source="#nrm-array" count="1" stride="3"/></technique_common></source>
    <vertices id="verts"><input semantic="POSITION" source="#pos"/></vertices>
    <polylist count="1"><input semantic="VERTEX" source="#verts" offset="0"/><input semantic="NORMAL" source="#nrm" offset="1"/>
      <vcount>4</vcount><p>0 0 1 0 2 0 3 0</p></polylist>
    <triangles count="1"><input semantic="VERTEX" source="#verts" offset="0"/><p>0 1 4</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="scene">
    <node id="camera"><matrix>1 0 0 7 0 1 0 7 0 0 1 7 0 0 0 1</matrix></node>
    <node id="square"><matrix>1 0 0 1000 0 1 0 0 0 0 1 0 0 0 0 1</matrix><instance_geometry url="#square-mesh"/></node>
  </visual_scene></library_visual_scenes>
</COLLADA>
"""


def test_collada_triangles_in_metres_with_node_transforms(tmp_path):
    (tmp_path / "square.dae").write_text(SQUARE_DAE)
    triangles = read_triangles(tmp_path / "square.dae")
    assert triangles.shape == (3, 3, 3)
    corners = triangles.reshape(-1, 3)
    assert corners.min(axis=0) == pytest.approx([1.0, 0.0, 0.0]) and corners.max(axis=0) == pytest.approx([1.01, 0.01, 0.01])
    apex = np.array([[1.0, 0, 0], [1.01, 0, 0], [1.005, 0.005, 0.01]])
    assert sum(np.allclose(t, apex) for t in triangles) == 1


def sphere_triangles(rings: int, segments: int, radius: float) -> np.ndarray:
    theta = np.linspace(0, np.pi, rings + 1)
    phi = np.linspace(0, 2 * np.pi, segments + 1)
    grid = radius * np.stack(
        [np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi), np.cos(theta)[:, None] * np.ones_like(phi)], axis=-1
    )
    quads = [(grid[i, j], grid[i + 1, j], grid[i + 1, j + 1], grid[i, j + 1]) for i in range(rings) for j in range(segments)]
    return np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])


def write_binary_stl(triangles: np.ndarray, path: Path) -> None:
    path.write_bytes(
        b"\0" * 80
        + struct.pack("<I", len(triangles))
        + b"".join(struct.pack("<12fH", 0, 0, 0, *t.reshape(-1), 0) for t in triangles.astype(np.float32))
    )


def test_heavy_visual_mesh_drawn_from_a_light_copy_of_the_same_shape(tmp_path):
    heavy = sphere_triangles(100, 100, 0.05)  # 20,000 triangles
    write_binary_stl(heavy, tmp_path / "ball.stl")
    write_binary_stl(heavy[:10], tmp_path / "chip.stl")
    mesh = '<geometry><mesh filename="{}"/></geometry>'
    (tmp_path / "bot.urdf").write_text(f"""<?xml version="1.0"?>
<robot name="bot">
  <link name="base"><visual>{mesh.format("ball.stl")}</visual><collision>{mesh.format("ball.stl")}</collision></link>
  <link name="tip"><visual>{mesh.format("chip.stl")}</visual></link>
  <joint name="j" type="fixed"><parent link="base"/><child link="tip"/></joint>
</robot>
""")
    assert simplify_visual_meshes(tmp_path / "bot.urdf") == ["ball.stl"]
    robot = ET.parse(tmp_path / "bot.urdf").getroot()
    assert [m.get("filename") for m in robot.iter("mesh")] == [f"ball{RENDER_SUFFIX}", "ball.stl", "chip.stl"]  # collisions kept
    light = read_triangles(tmp_path / f"ball{RENDER_SUFFIX}")
    assert 500 < len(light) <= MAX_TRIANGLES
    radii = np.linalg.norm(light.reshape(-1, 3), axis=1)
    assert radii.min() > 0.047 and radii.max() < 0.0501  # still the ball, within a grid cell
    assert simplify_visual_meshes(tmp_path / "bot.urdf") == []  # the copy is not simplified again
