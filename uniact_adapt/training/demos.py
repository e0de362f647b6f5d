"""Demonstrations for head training: a LeRobot v3 dataset checked against a robot workspace.

Any LeRobot v3 dataset works: ours from `uniact-adapt collect`, or one recorded elsewhere, whose
keys the workspace's `features.yaml` names. Here the dataset is checked against the workspace and
its gripper values mapped onto the interface's openings (a raw workspace takes the dataset's
action and state as they stand, and its interface, action names and bounds, from the dataset);
`uniact_adapt.data.reading` reads it: everything a head trains on except images into memory
(actions, proprio, episode boundaries, instructions), images per episode, in order, when the
feature cache is built.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.data.dataset_check import INFO_JSON
from uniact_adapt.data.features import DEGREES, dimensions_as_ours, repeated_names
from uniact_adapt.data.reading import (
    LocalDataset,
    camera_feature,
    feature_of,
    fingerprint_dataset,
    listed_names,
    read_features,
    read_local_dataset,
    vector_names,
)
from uniact_adapt.data.recording import EXPERT_COLUMNS, INFO_FILE, DatasetInfo, dataset_kinematics, read_info, state_names
from uniact_adapt.errors import UniactError
from uniact_adapt.interfaces import ActionBounds, RawInterface, RobotInterface, interface_names
from uniact_adapt.workspace import FEATURES_FILE, HEAD_FILE, ROBOT_FILE, Workspace


@dataclass(frozen=True)
class Demos:
    """What a head trains on: the dataset as read, with its actions and proprio in the workspace's layout."""

    dataset: LocalDataset  # episodes, instructions and the images, as the dataset holds them
    interface: RobotInterface | RawInterface  # the interface the actions are in
    actions: np.ndarray  # (N, A) in that interface
    proprio: np.ndarray | None  # (N, P) or None when the head does not use proprio
    camera_keys: dict[str, str]  # camera name → dataset key, for the cameras the head uses
    fingerprint: str  # content hash of the dataset files
    # (N, A) what a chunk's later entries are, when they differ from `actions`: see expert_path_actions.
    later_actions: np.ndarray | None = None
    # With features.yaml's state_dimensions: the dataset's state dimension names, in its order (the
    # head records them, so an exported policy reads the robot's state and writes its command in them).
    recorded_state_names: list[str] | None = None

    @property
    def num_frames(self) -> int:
        return len(self.actions)

    @property
    def episode_index(self) -> np.ndarray:
        """(N,) each frame's episode."""
        return self.dataset.episode_index

    @property
    def instructions(self) -> list[str]:
        """(N,) each frame's instruction."""
        return self.dataset.instructions

    @property
    def episodes(self) -> list[np.ndarray]:
        """Frame indices of each episode, in dataset order."""
        return self.dataset.episodes

    def episode_images(self, frames: np.ndarray, camera: str) -> torch.Tensor:
        """(T, 3, H, W) float images in [0, 1] of one camera for consecutive frames of one episode."""
        return self.dataset.episode_images(frames, self.camera_keys[camera])


def split_episodes(num_episodes: int, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Validation episodes are whole episodes, so no frame of one leaks into training."""
    order = np.random.default_rng(seed).permutation(num_episodes)
    count = min(int(round(num_episodes * fraction)), num_episodes - 1) if num_episodes > 1 else 0
    count = max(count, 1) if fraction > 0 and num_episodes >= 2 else count
    return np.sort(order[count:]), np.sort(order[:count])


def image_bytes(images: torch.Tensor) -> torch.Tensor:
    """[0, 1] float images as the uint8 images the augmentation takes."""
    return images.mul(255).round_().to(torch.uint8)


def load_views(demos: Demos, cameras: list[str]) -> torch.Tensor:
    """Every frame of the given cameras as uint8 (N, V, 3, H, W), for training a backbone on images.
    Episodes decode in threads (the decoder releases the GIL: about twice as fast on 2 cores) into
    one tensor allocated up front (concatenating them would hold the images twice: 2.5 GB more for
    200 AIRBOT demos)."""
    starts = np.cumsum([0, *(len(frames) for frames in demos.episodes)])

    def episode_views(episode: int) -> torch.Tensor:
        frames = demos.episodes[episode]
        return torch.stack([image_bytes(demos.episode_images(frames, camera)) for camera in cameras], dim=1)

    first = episode_views(0)
    views = torch.empty((int(starts[-1]), *first.shape[1:]), dtype=torch.uint8)
    views[: len(first)] = first

    def fill(episode: int) -> None:
        views[starts[episode] : starts[episode + 1]] = episode_views(episode)

    with ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1)) as pool:
        list(pool.map(fill, range(1, len(demos.episodes))))
    return views


def _action_size_fix(interface: RobotInterface, root: Path, shape: tuple, workspace_root: Path) -> str:
    """How to make a dataset's action fit the interface: `relabel` converts only datasets that
    `collect` recorded; for any other, the key or the layout must change, or the interface."""
    if (root / INFO_FILE).is_file():
        fix = f"convert the dataset with `uniact-adapt relabel {root} --interface {interface.name} --out NEW_FOLDER`"
    else:
        fix = (
            f"point `action:` in {workspace_root / FEATURES_FILE} at a dataset key holding these {interface.action_dim} values "
            "in this order, or record the action in this layout (`uniact-adapt interfaces` explains it)"
        )
    fitting = []
    for name in interface_names():
        try:
            if len(shape) == 1 and RobotInterface(name, interface.spec).action_dim == shape[0]:
                fitting.append(name)
        except ValueError:  # an interface for another number of arms
            pass
    if fitting:
        fix += f"; or, if the dataset's actions are in {' or '.join(fitting)}, set `interface:` in {workspace_root / ROBOT_FILE}"
    return fix


def check_action_feature(feature: dict, interface: RobotInterface, root: Path, key: str, workspace_root: Path) -> None:
    """The dataset's action matches the interface in size and, when the dataset names them, names."""
    shape = tuple(feature.get("shape", ()))
    expected = interface.action_names
    if shape != (len(expected),):
        raise UniactError(
            f"{root}: action {key!r} has shape {shape} but interface {interface.name} has {len(expected)} dims "
            f"({', '.join(expected)}); {_action_size_fix(interface, root, shape, workspace_root)}"
        )
    names = listed_names(feature)
    if names is not None and names != expected:
        differing = [f"{i}: {got!r} != {want!r}" for i, (got, want) in enumerate(zip(names, expected)) if got != want]
        raise UniactError(f"{root}: action names differ from interface {interface.name} at {'; '.join(differing[:4])}")


def _raw_vector_names(feature: dict, what: str, key: str, root: Path) -> list[str]:
    """A raw workspace's action or state, one vector of numbers per frame: its entries' names
    (those meta/info.json lists, else `<key>0`, `<key>1`, ...), each given once."""
    shape = tuple(feature.get("shape", ()))
    if len(shape) != 1 or shape[0] < 1 or not str(feature.get("dtype", "")).startswith(("float", "int")):
        raise UniactError(
            f"{root}: {what} {key!r} is a {feature.get('dtype')} feature of shape {shape}; interface raw needs a vector of numbers"
        )
    names = [str(name) for name in vector_names(feature, key)]
    repeated = repeated_names(names)
    if repeated:
        raise UniactError(f"{root / INFO_JSON}: features.{key}.names lists {', '.join(repeated)} twice; a raw head needs distinct names")
    return names


def open_demos(root: Path, workspace: Workspace, interface: RobotInterface | None = None) -> Demos:
    """Open and check a dataset for training a head of this workspace; a raw workspace's interface
    is made here, from the dataset."""
    root = Path(root)
    features = read_features(root)
    raw = workspace.raw
    interface = None if raw else interface or workspace.interface()
    mapping, head = workspace.features, workspace.head
    fix = f"edit {workspace.root / FEATURES_FILE}"

    action_feature = feature_of(features, mapping.action, root, "action", fix)
    if raw:
        raw_names = _raw_vector_names(action_feature, "action", mapping.action, root)
    elif mapping.action_dimensions is None:
        check_action_feature(action_feature, interface, root, mapping.action, workspace.root)
    else:
        _check_dimension_mapping(
            mapping.action_dimensions, action_feature, interface.action_names, "action", mapping.action, root, workspace
        )
    cameras = head.cameras
    # A missing camera usually means the demos were recorded with fewer cameras than head.yaml reads.
    camera_fix = (
        f"the head reads {', '.join(cameras)} ({workspace.root / HEAD_FILE}): collect with `--cameras {','.join(cameras)}` "
        f"or map the key in {workspace.root / FEATURES_FILE}"
    )
    camera_keys = {}
    for camera in cameras:
        if camera not in mapping.cameras:
            raise UniactError(f"{workspace.root / FEATURES_FILE}: cameras: no dataset key for camera {camera!r} used by head.yaml")
        camera_feature(features, mapping.cameras[camera], root, f"camera {camera!r}", camera_fix)
        camera_keys[camera] = mapping.cameras[camera]
    recorded_state_names = None
    if not raw and mapping.state_dimensions is not None:
        # Checked even for a head without proprio: an exported policy still reads the state, to start from.
        state = feature_of(features, mapping.state, root, "state", fix)
        _check_dimension_mapping(mapping.state_dimensions, state, state_names(interface.spec), "state", mapping.state, root, workspace)
        recorded_state_names = [str(name) for name in listed_names(state)]
    if head.use_proprio:
        state = feature_of(features, mapping.state, root, "state", fix)
        if raw:
            _raw_vector_names(state, "state", mapping.state, root)
        elif mapping.state_dimensions is None and tuple(state.get("shape", ())) != (interface.proprio_size,):
            raise UniactError(
                f"{root}: state {mapping.state!r} has shape {tuple(state.get('shape', ()))}, the {head.type.upper()} head of "
                f"{workspace.robot.name} ({len(workspace.robot.arms)} arm(s)) expects ({interface.proprio_size},): "
                f"joint positions then gripper openings, arms in {ROBOT_FILE} order"
            )

    dart_info = None if raw else _dart_collection_for_relative(root, workspace, interface)
    dataset = read_local_dataset(
        root,
        {
            mapping.action: "action",
            **({mapping.state: "state"} if head.use_proprio else {}),
            **({key: key for key in EXPERT_COLUMNS} if dart_info is not None else {}),
        },
    )
    if raw:
        actions = dataset.vectors[mapping.action]
        interface = RawInterface(raw_names, ActionBounds.measured(actions))
    else:
        actions = _grippers_as_openings(
            _ours(dataset.vectors[mapping.action], mapping.action_dimensions, action_feature),
            interface.gripper_indices,
            f"action {mapping.action!r}",
            root,
            workspace,
        )
        if (
            mapping.action_dimensions is not None
            and interface.arm_interface.frame == "joint space"
            and not interface.arm_interface.relative
        ):
            _check_joint_limits(actions, interface, "action", root, workspace)
    later_actions = expert_path_actions(root, dart_info, dataset, interface) if dart_info is not None else None
    proprio = None
    if head.use_proprio and raw:
        proprio = dataset.vectors[mapping.state]
    elif head.use_proprio:
        proprio = _grippers_as_openings(
            _ours(dataset.vectors[mapping.state], mapping.state_dimensions, state),
            interface.proprio_gripper_columns,
            f"state {mapping.state!r}",
            root,
            workspace,
        )
        if mapping.state_dimensions is not None:
            _check_joint_limits(proprio, interface, "state", root, workspace)
    return Demos(
        dataset=dataset,
        interface=interface,
        actions=actions,
        proprio=proprio,
        camera_keys=camera_keys,
        fingerprint=fingerprint_dataset(root),
        later_actions=later_actions,
        recorded_state_names=recorded_state_names,
    )


def _check_dimension_mapping(dimensions, feature: dict, ours: list[str], what: str, key: str, root: Path, workspace: Workspace) -> None:
    """features.yaml's `<what>_dimensions` has one entry per dimension of ours, each naming one of the dataset's."""
    field = f"{workspace.root / FEATURES_FILE}: {what}_dimensions"
    if len(dimensions) != len(ours):
        raise UniactError(f"{field} has {len(dimensions)} entries; {workspace.robot.name}'s {what} has {len(ours)}: {', '.join(ours)}")
    names = listed_names(feature)
    if names is None:
        raise UniactError(f"{root}: {what} {key!r} lists no dimension names, so {field} cannot name them")
    repeated = repeated_names(names)
    if repeated:
        raise UniactError(f"{root / INFO_JSON}: features.{key}.names lists {', '.join(repeated)} twice, so {field} cannot name it")
    for index, dimension in enumerate(dimensions):
        if dimension.name not in names:
            raise UniactError(
                f"{field}[{index}] ({ours[index]}): the dataset's {what} {key!r} has no dimension {dimension.name!r}; "
                f"it has {', '.join(map(str, names))}"
            )


def _ours(values: np.ndarray, dimensions, feature: dict) -> np.ndarray:
    """The dataset's vectors in our layout and units (unchanged without a dimension mapping)."""
    if dimensions is None:
        return values
    return dimensions_as_ours(values, dimensions, listed_names(feature))


# How far past a URDF joint limit a converted value may lie (a calibration's offset), not a wrong scale.
JOINT_LIMIT_TOLERANCE = 0.05  # rad (m for a prismatic joint)


def _check_joint_limits(values: np.ndarray, interface: RobotInterface, what: str, root: Path, workspace: Workspace) -> None:
    """Converted joint positions lie within the URDF limits, else the mapping's scale or offset is wrong.
    The state holds every arm's joints first; an action holds each arm's joints in its own slice."""
    for arm, layout in zip(interface.spec.arms, interface.layout):
        columns = range(layout.joints.start, layout.joints.stop) if what == "state" else range(layout.dims.start, layout.dims.stop)
        for column, joint, lower, upper in zip(columns, arm.joints, arm.lower, arm.upper):
            low, high = float(values[:, column].min()), float(values[:, column].max())
            if low < lower - JOINT_LIMIT_TOLERANCE or high > upper + JOINT_LIMIT_TOLERANCE:
                raise UniactError(
                    f"{root}: {what} dimension {column} ({joint}) converted by {workspace.root / FEATURES_FILE} "
                    f"{what}_dimensions[{column}] goes from {low:.3g} to {high:.3g}, outside the joint's limits "
                    f"[{lower:.3g}, {upper:.3g}] (rad); check its scale and offset (degrees to radians: scale {DEGREES:.7f})"
                )


def _dart_collection_for_relative(root: Path, workspace: Workspace, interface: RobotInterface) -> DatasetInfo | None:
    """The dataset's info when the head learns a relative interface from a DART collection of ours
    (its `action` column), else None."""
    ours = workspace.features.action == "action" and workspace.features.action_dimensions is None
    if not interface.arm_interface.relative or not ours or not (root / INFO_FILE).is_file():
        return None
    info = read_info(root)
    return info if info.dart_noise > 0 else None


def expert_path_actions(root: Path, info: DatasetInfo, dataset: LocalDataset, interface: RobotInterface) -> np.ndarray:
    """(N, A): each frame's action along the expert's own path, from the expert's previous command.

    In a DART collection the recorded action leads from the perturbed command in force back to the
    expert's command. That is the right first action of a chunk, but a relative chunk made of
    recorded actions would undo the perturbation at every one of its steps, although the policy,
    executing its own chunk, only needs it undone once: its later entries follow the expert's path."""
    kinematics = dataset_kinematics(root, info)
    joints, grippers = (dataset.vectors[key] for key in EXPERT_COLUMNS)
    actions = np.zeros((len(joints), interface.action_dim))
    for frames, meta in zip(dataset.episodes, info.episodes):
        actions[frames] = interface.relabel(kinematics, joints[frames], grippers[frames], np.array(meta.start_joints))
    return actions


# How far outside [0, 1] a gripper opening may go (a recording's overshoot), not a mistaken scale.
GRIPPER_TOLERANCE = 0.05


def _grippers_as_openings(values: np.ndarray, columns: list[int], what: str, root: Path, workspace: Workspace) -> np.ndarray:
    """The values with their gripper columns mapped by features.yaml's gripper_range onto the
    interface's openings (0 = closed, 1 = open), refusing a gripper recorded on another scale."""
    recorded = values[:, columns]
    openings = workspace.features.gripper_opening(recorded)
    low, high = float(openings.min()), float(openings.max())
    if low < -GRIPPER_TOLERANCE or high > 1 + GRIPPER_TOLERANCE:
        raise UniactError(
            f"{root}: {what} gripper values go from {recorded.min():g} to {recorded.max():g}, which gripper_range "
            f"{list(workspace.features.gripper_range)} maps to {low:.3g}..{high:.3g}, outside the interface's 0 (closed) to 1 (open); "
            f"set `gripper_range: [CLOSED, OPEN]` in {workspace.root / FEATURES_FILE} to the values this dataset records "
            f"for a closed and an open gripper (e.g. [0, 100] for a percentage)"
        )
    values = values.copy()
    values[:, columns] = openings
    return values


def action_chunks(
    actions: np.ndarray, episode_index: np.ndarray, chunk_length: int, later_actions: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Targets (N, chunk, A) = each frame's action and the next chunk_length - 1 of its episode
    (taken from `later_actions` when given), and the mask (N, chunk) that is True past the episode
    end (targets there are zero)."""
    n = len(actions)
    offsets = np.arange(chunk_length)
    index = np.arange(n)[:, None] + offsets[None, :]
    past_end = (index >= n) | (episode_index[np.minimum(index, n - 1)] != episode_index[:, None])
    targets = (actions if later_actions is None else later_actions)[np.minimum(index, n - 1)]
    targets[:, 0] = actions
    targets[past_end] = 0.0
    return targets, past_end
