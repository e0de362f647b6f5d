"""A simulated environment of a robot workspace: one task, actions in one control interface.

    env = workspace.sim_env()        # uniact_adapt.workspace.Workspace.sim_env
    observation = env.reset(seed=3)
    result = env.step(action)        # an action of the interface, e.g. from a policy

Actions go through `InterfaceExecutor` (IK for end-effector interfaces, relative actions on the
commanded target, the safety envelope), exactly as on the real robot; a non-finite action is
refused and the last safe command held (`StepResult.command.refused`). An episode is a pure
function of its seed: the seed drives the scene (randomization) and the task (object layout)
through separate streams, so turning randomization on does not move the objects.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces import InterfaceExecutor, JointCommand, RobotInterface
from uniact_adapt.robot.kinematics import RobotKinematics
from uniact_adapt.robot.spec import RobotSpec
from uniact_adapt.sim.robot import SimRobot
from uniact_adapt.sim.scene import Camera, Scene, SceneConfig
from uniact_adapt.sim.task_config import TaskConfig
from uniact_adapt.sim.tasks import Task, TaskEpisode
from uniact_adapt.sim.tasks.reach import RobotGeometry
from uniact_adapt.sim.tasks.tabletop import Region
from uniact_adapt.sim.waypoints import ExpertCommand

WORLD_POSE = (np.zeros(3), np.eye(3))
# Object slots of `Observation.pixels`: the most task objects a task has (stack_cube's cube and
# cuboid, pick_place's cubes and trays, ...).
MAX_OBJECTS = 8


@dataclass(frozen=True)
class Observation:
    images: dict[str, np.ndarray]  # camera name → (H, W, 3) uint8, only the rendered cameras
    state: np.ndarray  # measured arm joints (arms concatenated), then one gripper opening per arm
    tcp_pose: np.ndarray  # per arm: TCP x, y, z, qx, qy, qz, qw in the arm's base frame
    # camera name → (arms + MAX_OBJECTS, 3): where each arm's TCP, then each task object, is in
    # the image (x, y as `Camera.image_positions`) and whether the slot holds one (1) or is empty (0)
    pixels: dict[str, np.ndarray]


@dataclass(frozen=True)
class StepResult:
    observation: Observation
    success: bool  # the task's goal holds after this step
    command: JointCommand  # what the interface turned the action into


def robot_geometry(spec: RobotSpec, kinematics: RobotKinematics, task_config: TaskConfig) -> RobotGeometry:
    """The robot's geometry as tasks see it, with task.yaml's object region where it sets one."""
    override = task_config.object_region
    return RobotGeometry(spec, kinematics, Region(tuple(override.x), tuple(override.y)) if override is not None else None)


class SimEnv:
    def __init__(
        self,
        spec: RobotSpec,
        urdf_path: Path,
        kinematics: RobotKinematics,
        task: Task,
        variant: str,
        interface: RobotInterface,
        cameras: list[str] | None = None,
        scene_config: SceneConfig = SceneConfig(),
    ):
        """`cameras`: the spec cameras to render (default all; [] renders none, for speed)."""
        self.spec, self.urdf_path, self.kinematics = spec, urdf_path, kinematics
        self.task, self.variant, self.interface = task, variant, interface
        names = spec.camera_names if cameras is None else list(cameras)
        unknown = [n for n in names if n not in spec.camera_names]
        if unknown:
            raise UniactError(f"unknown camera {unknown[0]!r}; {spec.name} has cameras: {', '.join(spec.camera_names)}")
        self.camera_specs = [spec.camera(n) for n in names]
        self.scene = Scene(scene_config, spec.control_rate_hz)
        self.home = np.concatenate([arm.home for arm in spec.arms])
        self.robot: SimRobot | None = None
        self.episode: TaskEpisode | None = None
        self.executor: InterfaceExecutor | None = None
        self._cameras: list[Camera] = []

    def close(self) -> None:
        self.scene.close()

    def reset(self, seed: int, start_joints: np.ndarray | None = None) -> Observation:
        """Rebuild the world for this seed with the robot at `start_joints` (default: home),
        gripper open; that posture is also the command in force before the first action."""
        scene_rng, task_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
        q_start = self.home.copy() if start_joints is None else np.asarray(start_joints, dtype=float)
        if q_start.shape != self.home.shape:
            raise UniactError(f"start joints have shape {q_start.shape}, {self.spec.name} has {self.home.shape[0]} arm joints")
        self.scene.reset(scene_rng)
        self._cameras = self.scene.cameras(self.camera_specs, scene_rng)
        self.robot = SimRobot(self.scene, self.spec, self.urdf_path)
        gripper_open = np.ones(len(self.spec.arms))
        self.robot.reset(q_start, gripper_open)
        self.episode = self.task.build(self.scene, self.robot, self.variant, task_rng)
        self.executor = InterfaceExecutor(self.interface, self.kinematics, q_start, gripper_open)
        # Let the spawned objects settle on the table before the first observation.
        for _ in range(2):
            self.scene.step()
        return self.observe()

    @property
    def instruction(self) -> str:
        return self.episode.instruction

    @property
    def q_commanded(self) -> np.ndarray:
        """The joint command in force (the base of relative actions)."""
        return self.executor.q_commanded.copy()

    def expert(self) -> Iterator[ExpertCommand]:
        """The task's scripted expert for this episode, from the command in force."""
        return self.episode.expert(self.kinematics, ExpertCommand(q=self.q_commanded, gripper=self.executor.gripper_commanded.copy()))

    def expert_actions(self) -> Iterator[np.ndarray]:
        """The expert's commands as actions of this env's interface, each relative to the command in
        force when it is drawn (so draw one per step)."""
        for command in self.expert():
            yield self.action_for(command)

    def action_for(self, command: ExpertCommand) -> np.ndarray:
        """The action of this env's interface that takes the command in force to `command`."""
        return self.interface.relabel(self.kinematics, command.q[None], command.gripper[None], self.q_commanded)[0]

    def step(self, action: np.ndarray) -> StepResult:
        command = self.executor.step(action)
        self.robot.command(command.q, command.gripper)
        self.scene.step()
        return StepResult(observation=self.observe(), success=self.episode.success(), command=command)

    def observe(self) -> Observation:
        tcps = [self.robot.frame_pose(arm.tcp_frame)[0] for arm in self.spec.arms]
        objects = self.episode.object_centres()
        if len(objects) > MAX_OBJECTS:
            raise UniactError(f"task {self.task.name!r} has {len(objects)} objects, more than the {MAX_OBJECTS} observations record")
        points = np.stack(tcps + objects)
        images, pixels = {}, {}
        for camera in self._cameras:
            frame = camera.spec.frame
            pose = WORLD_POSE if frame == "world" else self.robot.frame_pose(frame)
            images[camera.spec.name] = self.scene.render(camera, *pose)
            slots = np.zeros((len(tcps) + MAX_OBJECTS, 3))
            slots[: len(points)] = np.concatenate([camera.image_positions(points, *pose), np.ones((len(points), 1))], axis=1)
            pixels[camera.spec.name] = slots
        state = np.concatenate([self.robot.joint_positions(), self.robot.gripper_openings()])
        return Observation(images=images, state=state, tcp_pose=self.robot.tcp_poses(), pixels=pixels)
