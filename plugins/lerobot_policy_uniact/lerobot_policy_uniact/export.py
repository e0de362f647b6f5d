"""`uniact-adapt export`: a head and its workspace as a folder LeRobot loads with `--policy.path`.

The folder holds config.json (type `uniact`), the two processors' JSON, `workspace/` (robot.yaml,
head.yaml, task.yaml, features.yaml and the URDF, whose kinematics the interface and the safety
envelope need; a raw workspace has neither task.yaml nor URDF) and `heads/` (the one head). The
extractor is referenced by name and weights hash, never copied: the embedded uniact-mini ships
with uniact-adapt, the official one is a local path.
Where features.yaml maps the training dataset's state (`state_dimensions`), the policy reads the
state and writes its joint command in the names the head recorded (config.json's `state_names`),
so a mapping that cannot write every one of them back is refused here.
It is written to a staging folder and renamed, so a folder at `out` is always complete.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_policy_uniact.configuration_uniact import UniactConfig
from lerobot_policy_uniact.modeling_uniact import HEADS_DIR, WORKSPACE_DIR, UniactPolicy
from lerobot_policy_uniact.processor_uniact import make_uniact_pre_post_processors
from uniact_adapt.errors import UniactError
from uniact_adapt.heads.checkpoint import METADATA_SUFFIX, WEIGHTS_SUFFIX
from uniact_adapt.policy import Policy
from uniact_adapt.workspace import FEATURES_FILE, HEAD_FILE, ROBOT_FILE, TASK_FILE


def _copy_workspace(policy: Policy, into: Path) -> None:
    """The workspace's configs and its URDF; a URDF in a subfolder travels with that subfolder (its meshes)."""
    workspace = policy.workspace
    into.mkdir(parents=True)
    for name in (ROBOT_FILE, HEAD_FILE, FEATURES_FILE) + (() if workspace.raw else (TASK_FILE,)):
        shutil.copy2(workspace.root / name, into / name)
    if workspace.raw:
        return
    urdf = Path(workspace.urdf_path).resolve()
    root = workspace.root.resolve()
    if not urdf.is_relative_to(root):
        raise UniactError(f"{workspace.root / ROBOT_FILE}: the URDF {urdf} lies outside the workspace; copy it in before exporting")
    relative = urdf.relative_to(root)
    if len(relative.parts) == 1:
        shutil.copy2(urdf, into / relative)
    else:
        shutil.copytree(root / relative.parts[0], into / relative.parts[0])


def export_policy(
    workspace: Path,
    head: Path,
    out: Path,
    *,
    head_name: str | None = None,
    instruction: str = "",
    extractor_checkpoint: Path | None = None,
    extractor_processor: Path | None = None,
) -> Path:
    out = Path(out)
    if out.exists():
        raise UniactError(f"{out} already exists; choose another --out")
    policy = Policy.load(workspace, head, head_name=head_name, checkpoint=extractor_checkpoint, processor=extractor_processor)
    workspace_config, metadata = policy.workspace, policy.metadata
    spec = workspace_config.robot
    cameras = {camera: spec.camera(camera) for camera in metadata.head.cameras}
    # What select_action returns: a raw head's own action; else the joint command (joints, then
    # grippers), in the layout of the state, which the executor starts from: ours, or the recorded
    # state's names where features.yaml maps them (a raw head records none and maps nothing).
    state_names = metadata.recorded_state_names
    problem = workspace_config.features.state_write_back_problem(state_names)
    if problem is not None:
        raise UniactError(f"{workspace_config.root / FEATURES_FILE}: {problem}")
    if workspace_config.raw:
        command, state = len(metadata.action_names), metadata.inputs.proprio_dim
    else:
        command = state = len(state_names) if state_names is not None else policy.interface.proprio_size
    identity = policy.extractor.identity()
    config = UniactConfig(
        device="cpu",
        head_name=policy.head_name,
        extractor=identity.name,
        extractor_weights_sha256=identity.weights_sha256,
        extractor_checkpoint=str(Path(extractor_checkpoint).resolve()) if extractor_checkpoint else None,
        extractor_processor=str(Path(extractor_processor).resolve()) if extractor_processor else None,
        instruction=instruction,
        execution=policy.execution,
        chunk_size=policy.chunk_length,
        state_names=state_names,
        input_features={
            **{
                workspace_config.features.cameras[name]: PolicyFeature(type=FeatureType.VISUAL, shape=(3, camera.height, camera.width))
                for name, camera in cameras.items()
            },
            **({workspace_config.features.state: PolicyFeature(type=FeatureType.STATE, shape=(state,))} if state else {}),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(command,))},
    )
    staging = out.with_name(f".{out.name}.staging")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        _copy_workspace(policy, staging / WORKSPACE_DIR)
        (staging / HEADS_DIR).mkdir()
        for suffix in (WEIGHTS_SUFFIX, METADATA_SUFFIX):
            shutil.copy2(Path(policy.head_folder) / f"{policy.head_name}{suffix}", staging / HEADS_DIR / f"{policy.head_name}{suffix}")
        config._save_pretrained(staging)
        for pipeline in make_uniact_pre_post_processors(config):
            pipeline.save_pretrained(staging)
        UniactPolicy.from_pretrained(staging)  # a folder that does not load must not appear at `out`
        out.parent.mkdir(parents=True, exist_ok=True)
        staging.rename(out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out
