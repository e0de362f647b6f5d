"""The simulated world around a robot: a table, a light, the spec's cameras and primitive objects.

PyBullet runs headless (`p.DIRECT`) and renders with TinyRenderer, the CPU rasterizer, whose cost
grows with the number of triangles: everything spawned here is a primitive (a box is 12
triangles), so the robot dominates the render time.

The table top is the plane z = 0 of the world; objects rest on it. Every random choice of a
scene (table colour, light direction, camera jitter) comes from the generator passed to
`Scene.reset`, so an episode is a pure function of its seed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pydantic

from uniact_adapt.config import StrictModel
from uniact_adapt.robot.spec import CameraSpec
from uniact_adapt.robot.urdf import quiet_c_output

with quiet_c_output():
    import pybullet as p  # prints its build time on first import

TABLE_RGBA = (0.62, 0.5, 0.38, 1.0)
TABLE_CENTRE_XY = (0.3, 0.0)
DEFAULT_LIGHT_DIRECTION = (0.4, 0.6, 1.0)


class SceneConfig(StrictModel):
    """How a scene is simulated and rendered; the randomization options are off by default."""

    # Physics rate; the control tick is split into ceil(physics_hz / control_rate_hz) equal substeps.
    physics_hz: float = pydantic.Field(240.0, ge=60.0, le=2000.0)
    # TinyRenderer shadows: a depth cue for the policy, at some render cost.
    shadows: bool = True
    randomize_table_colour: bool = False
    randomize_light: bool = False
    # Each camera's position and look-at point move by up to this much (m, uniform per axis).
    camera_jitter: float = pydantic.Field(0.0, ge=0.0, le=0.05)

    @classmethod
    def randomized(cls) -> SceneConfig:
        """Every domain-randomization option on, at magnitudes that keep the task in view."""
        return cls(randomize_table_colour=True, randomize_light=True, camera_jitter=0.01)


@dataclass(frozen=True)
class Primitive:
    """A rigid primitive object. Sizes in metres: box (x, y, z) full lengths, cylinder
    (radius, height), sphere (radius,)."""

    shape: Literal["box", "cylinder", "sphere"]
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    mass: float = 0.05
    # High enough for the fingers to hold a cube without slip (the URDF fingers use 1.5).
    lateral_friction: float = 1.2

    @property
    def height(self) -> float:
        if self.shape == "box":
            return self.size[2]
        return self.size[1] if self.shape == "cylinder" else 2 * self.size[0]

    @property
    def footprint_radius(self) -> float:
        """Radius of a circle that holds the footprint whatever the yaw (for non-overlapping layouts)."""
        if self.shape == "box":
            return math.hypot(self.size[0], self.size[1]) / 2
        return self.size[0]


# Large enough to fill every template camera's view; its top surface is z = 0.
TABLE = Primitive("box", (1.2, 1.6, 0.04), TABLE_RGBA, mass=0.0, lateral_friction=1.0)


def projection_matrix(camera: CameraSpec) -> list[float]:
    """OpenGL projection (column-major, as PyBullet takes it) of a pinhole camera.

    Pixel rows grow downwards: v = cy - fy * y / depth in OpenGL camera axes (y up, looking -z).
    """
    w, h, k = camera.width, camera.height, camera.intrinsics
    n, f = camera.near, camera.far
    matrix = np.array(
        [
            [2 * k.fx / w, 0.0, 1 - 2 * k.cx / w, 0.0],
            [0.0, 2 * k.fy / h, 2 * k.cy / h - 1, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return matrix.T.reshape(-1).tolist()


class Camera:
    """A spec camera ready to render: its projection is fixed, its view follows its frame."""

    def __init__(self, spec: CameraSpec, position_offset=(0.0, 0.0, 0.0), look_at_offset=(0.0, 0.0, 0.0)):
        """The offsets (in the camera's frame) are this episode's jitter."""
        self.spec = spec
        self.projection = projection_matrix(spec)
        self._position = np.asarray(spec.position, dtype=float) + np.asarray(position_offset, dtype=float)
        self._look_at = np.asarray(spec.look_at, dtype=float) + np.asarray(look_at_offset, dtype=float)
        self._up = np.asarray(spec.up, dtype=float)

    def view_matrix(self, frame_position: np.ndarray, frame_rotation: np.ndarray) -> list[float]:
        """The view for the camera frame's current world pose (identity for `world`)."""
        eye = frame_position + frame_rotation @ self._position
        target = frame_position + frame_rotation @ self._look_at
        return list(p.computeViewMatrix(eye.tolist(), target.tolist(), (frame_rotation @ self._up).tolist()))

    def image_positions(self, points: np.ndarray, frame_position: np.ndarray, frame_rotation: np.ndarray) -> np.ndarray:
        """(N, 3) world points → (N, 2) image positions: x right and y down, -1 to 1 across the
        image (the convention of the extractors' coordinate channels); outside that range when
        out of view."""
        view = np.asarray(self.view_matrix(frame_position, frame_rotation)).reshape(4, 4).T
        projection = np.asarray(self.projection).reshape(4, 4).T
        clip = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ (projection @ view).T
        ndc = clip[:, :2] / clip[:, 3:4]
        return np.stack([ndc[:, 0], -ndc[:, 1]], axis=1)


def place_apart(
    rng: np.random.Generator,
    radii: list[float],
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    gap: float,
    occupied: list[tuple[np.ndarray, float]] = (),
    tries: int = 2000,
) -> list[np.ndarray]:
    """Centres (x, y) in the region for circles of the given radii, each at least `gap` from the
    others and from the `occupied` circles (centre, radius). Sampled by rejection, in order."""
    placed = [(np.asarray(c, dtype=float), r) for c, r in occupied]
    centres = []
    for radius in radii:
        for _ in range(tries):
            candidate = np.array([rng.uniform(*x_range), rng.uniform(*y_range)])
            if all(np.linalg.norm(candidate - c) >= radius + r + gap for c, r in placed):
                break
        else:
            raise RuntimeError(f"no room for an object of radius {radius} m after {tries} tries: the layout is too crowded")
        placed.append((candidate, radius))
        centres.append(candidate)
    return centres


class Scene:
    """One PyBullet client holding the table, the light and spawned objects."""

    def __init__(self, config: SceneConfig, control_rate_hz: float):
        self.config = config
        self.substeps = math.ceil(config.physics_hz / control_rate_hz)
        self.timestep = 1.0 / (control_rate_hz * self.substeps)
        with quiet_c_output():
            self.client = p.connect(p.DIRECT)
        self.light_direction = DEFAULT_LIGHT_DIRECTION
        self.table_rgba = TABLE_RGBA
        self.table = -1

    def close(self) -> None:
        if self.client >= 0:
            p.disconnect(self.client)
            self.client = -1

    def reset(self, rng: np.random.Generator) -> None:
        """Empty the world (fresh solver state: an episode depends on its seed only), then lay
        the table and draw this episode's light and table colour."""
        p.resetSimulation(physicsClientId=self.client)
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setTimeStep(self.timestep, physicsClientId=self.client)
        self.table_rgba = TABLE_RGBA
        if self.config.randomize_table_colour:
            self.table_rgba = (*rng.uniform(0.25, 0.85, size=3).round(3).tolist(), 1.0)
        self.light_direction = DEFAULT_LIGHT_DIRECTION
        if self.config.randomize_light:
            azimuth, elevation = rng.uniform(-math.pi, math.pi), rng.uniform(math.radians(35), math.radians(80))
            self.light_direction = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation))
        table = dataclasses.replace(TABLE, rgba=self.table_rgba)
        self.table = self.spawn(table, np.array(TABLE_CENTRE_XY), z=-table.height)

    def cameras(self, specs: list[CameraSpec], rng: np.random.Generator) -> list[Camera]:
        """This episode's cameras: the specs, each moved by the configured jitter."""
        jitter = self.config.camera_jitter
        if not jitter:
            return [Camera(spec) for spec in specs]
        return [Camera(spec, rng.uniform(-jitter, jitter, 3), rng.uniform(-jitter, jitter, 3)) for spec in specs]

    def spawn(self, primitive: Primitive, xy: np.ndarray, yaw: float = 0.0, z: float = 0.0) -> int:
        """A body resting with its bottom at height `z` (default: on the table); returns its id."""
        client, size, rgba = self.client, primitive.size, list(primitive.rgba)
        if primitive.shape == "box":
            half = [s / 2 for s in size]
            collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
        elif primitive.shape == "cylinder":
            radius, height = size
            collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=height, physicsClientId=client)
            # The visual API calls the height "length".
            visual = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=rgba, physicsClientId=client)
        else:
            (radius,) = size
            collision = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=client)
            visual = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=rgba, physicsClientId=client)
        body = p.createMultiBody(
            baseMass=primitive.mass,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual,
            basePosition=[float(xy[0]), float(xy[1]), z + primitive.height / 2],
            baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
            physicsClientId=client,
        )
        # Rolling and spinning friction stop spheres and cylinders from drifting away when brushed.
        p.changeDynamics(
            body,
            -1,
            lateralFriction=primitive.lateral_friction,
            rollingFriction=1e-4,
            spinningFriction=1e-3,
            physicsClientId=client,
        )
        return body

    def step(self) -> None:
        """One control tick of physics."""
        for _ in range(self.substeps):
            p.stepSimulation(physicsClientId=self.client)

    def pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of a spawned object (its centre)."""
        position, quaternion = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return np.array(position), np.array(p.getMatrixFromQuaternion(quaternion)).reshape(3, 3)

    def in_contact(self, body_a: int, body_b: int) -> bool:
        return bool(p.getContactPoints(bodyA=body_a, bodyB=body_b, physicsClientId=self.client))

    def render(self, camera: Camera, frame_position: np.ndarray, frame_rotation: np.ndarray) -> np.ndarray:
        """An RGB image (H, W, 3) uint8 from the camera whose frame is at the given world pose."""
        spec = camera.spec
        _, _, rgba, _, _ = p.getCameraImage(
            spec.width,
            spec.height,
            camera.view_matrix(frame_position, frame_rotation),
            camera.projection,
            lightDirection=list(self.light_direction),
            shadow=int(self.config.shadows),
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(spec.height, spec.width, 4)[:, :, :3].copy()
