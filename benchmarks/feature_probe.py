"""Where is the cube? How much of it each frozen feature of an extractor can say, from the first frame.

    python -m benchmarks.feature_probe --json          # writes benchmarks/results/feature_probe.json
    python -m benchmarks.feature_probe --dataset DEMOS --workspace WS --results OUT.json

A head can only act on what its inputs encode. At an episode's first frame the arm is at home and
only the objects differ, so the expert's arm command at the moment it starts closing the gripper
(the grasp pose: the cube's position and yaw in joint space) is a function of what the camera
sees. For every feature the toolkit can give a head (u*, the extractor's pre-codebook feature,
the vision backbone's mean token and all its tokens), this fits a ridge regression from the
first-frame feature to that grasp pose and reports its 5-fold cross-validated R² per joint
(1: decoded perfectly; 0: no better than the mean grasp pose). The regularization is the best of
a small grid, per feature. Each extractor is compared with its randomly initialized twin.

The default dataset is the transfer benchmark's (`benchmarks/transfer.py`: AIRBOT `stack_cube`
easy, 100 demos, seeds 0..99); it is collected first if missing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
RIDGE_GRID = (1.0, 10.0, 100.0, 1000.0)
FOLDS = 5


def cross_validated_r2(features: np.ndarray, targets: np.ndarray, ridge: float) -> np.ndarray:
    """Per target column, R² of kernel ridge regression (linear kernel, standardized features)."""
    folds = np.arange(len(features)) % FOLDS
    predicted = np.zeros_like(targets)
    for fold in range(FOLDS):
        train, test = folds != fold, folds == fold
        mean, std = features[train].mean(0), features[train].std(0) + 1e-6
        a_train, a_test = (features[train] - mean) / std, (features[test] - mean) / std
        offset = targets[train].mean(0)
        weights = np.linalg.solve(a_train @ a_train.T + ridge * np.eye(len(a_train)), targets[train] - offset)
        predicted[test] = a_test @ a_train.T @ weights + offset
    variance = ((targets - targets.mean(0)) ** 2).sum(0)
    return 1.0 - ((predicted - targets) ** 2).sum(0) / np.maximum(variance, 1e-12)


def display_path(path: Path) -> str:
    """Repository-relative where possible, so the committed results name no machine's folders."""
    path = path.resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def grasp_poses(actions_per_episode: list[np.ndarray], joints: int) -> np.ndarray:
    """The arm command of each episode at the first step whose gripper command is below fully open."""
    poses = []
    for actions in actions_per_episode:
        closing = np.flatnonzero(actions[:, joints] < 1.0)
        poses.append(actions[closing[0] if len(closing) else len(actions) - 1, :joints])
    return np.stack(poses)


@torch.no_grad()
def first_frame_features(extractor, images: torch.Tensor, instructions: list[str]) -> dict[str, np.ndarray]:
    """(N, 3, H, W) uint8 first frames → each feature a head can get, flattened per episode."""
    tokens = extractor.vision_backbone(images[:, None]).tokens[:, 0]
    feature = extractor.features(images, instructions)
    return {
        "u": extractor.codebook(feature, "hard").u.numpy(),
        "extractor_feature": feature.numpy(),
        "backbone_mean": tokens.mean(1).numpy(),
        "backbone_tokens": tokens.flatten(1).numpy(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=ROOT / "runs" / "bench-transfer" / "demos_100")
    parser.add_argument("--workspace", type=Path, default=ROOT / "runs" / "bench-transfer" / "airbot")
    parser.add_argument(
        "--extractors",
        nargs="+",
        default=["uniact-mini", "uniact-mini-random"],
        help="extractor names; uniact-mini@RUN is a pretraining run's extractor (`--checkpoint RUN`)",
    )
    parser.add_argument("--camera", default="primary")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "feature_probe.json")
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    args = parser.parse_args()

    from benchmarks.benchmark_setup import workspace_at
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.data.reading import episode_columns
    from uniact_adapt.data.recording import open_dataset, read_info
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.robot.urdf import quiet_c_output

    torch.manual_seed(0)
    commands = []
    if not (args.dataset / "meta" / "info.json").exists():
        workspace = workspace_at(args.workspace, "airbot", interface="abs_joint")
        collect(workspace, args.dataset, CollectConfig(episodes=100, variant="easy", workers=2, cameras=[args.camera]))
        commands.append(f"uniact-adapt collect {args.workspace} --episodes 100 --variant easy --cameras {args.camera} --out {args.dataset}")
    info = read_info(args.dataset)
    if info.interface != "abs_joint":
        raise SystemExit(f"{args.dataset}: the probe reads grasp poses in joint space, so it needs an abs_joint dataset")
    with quiet_c_output():
        dataset = open_dataset(args.dataset)
    starts = [int(s) for s in dataset.meta.episodes["dataset_from_index"]]
    key = f"observation.images.{args.camera}"
    images = torch.stack([(dataset[s][key] * 255).round().to(torch.uint8) for s in starts])
    instructions = [dataset[s]["task"] for s in starts]
    action_names = dataset.meta.features["action"]["names"]
    joints = len(action_names) - 1  # abs_joint: the arm's joints, then the gripper
    targets = grasp_poses([episode["action"] for episode in episode_columns(dataset, ["action"])], joints)
    moving = [j for j in range(joints) if targets[:, j].std() > 1e-3]  # a joint the expert never moves says nothing

    r2: dict[str, dict] = {}
    for name in args.extractors:
        base, _, run = name.partition("@")
        extractor = load_extractor(base, Path(run) if run else None, None, "cpu").eval()
        for feature, values in first_frame_features(extractor, images, instructions).items():
            values = values.astype(np.float64)
            scores = max((cross_validated_r2(values, targets[:, moving], ridge) for ridge in RIDGE_GRID), key=np.mean)
            r2[f"{name}/{feature}"] = {
                "dim": values.shape[1],
                "mean": round(float(scores.mean()), 3),
                "per_joint": {action_names[j]: round(float(s), 3) for j, s in zip(moving, scores)},
            }
    results = {
        "question": "R² of the grasp pose (arm command when the gripper starts closing) from the first frame's feature",
        "dataset": display_path(args.dataset),
        "episodes": len(starts),
        "camera": args.camera,
        "camera_pose": info.robot.camera(args.camera).model_dump(mode="json", include={"frame", "position", "look_at"}),
        "folds": FOLDS,
        "ridge_grid": list(RIDGE_GRID),
        "r2": r2,
        "commands": [*commands, " ".join(["python -m benchmarks.feature_probe", *sys.argv[1:]])],
    }
    args.results.parent.mkdir(parents=True, exist_ok=True)
    temporary = args.results.with_suffix(".tmp")
    temporary.write_text(json.dumps(results, indent=2) + "\n")
    temporary.replace(args.results)
    if args.json:
        print(json.dumps(results))
    else:
        for feature, score in r2.items():
            print(f"{feature:40s} dim {score['dim']:5d}  mean R² {score['mean']:6.3f}  {score['per_joint']}")


if __name__ == "__main__":
    main()
