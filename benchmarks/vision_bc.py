"""Which frozen vision features let the closed-loop MLP solve AIRBOT stack_cube? The perception side
of `benchmarks/privileged_bc.py`.

    python -m benchmarks.vision_bc --json        # writes benchmarks/results/vision_bc.json
    python -m benchmarks.vision_bc --settings uniact-mini:keypoints --eval-episodes 10 --results /tmp/v.json
    python -m benchmarks.vision_bc --settings run:objects --pretrain-run RUN --eval-episodes 20 --results R.json

privileged_bc.py gives the MLP the true object poses; here the same MLP, training and execution
(512-512, 16-step chunks, proprio noise 0.05, temporal ensembling) get, instead, features of the
primary and wrist views from a frozen uniact-mini vision backbone, plus the measured joints and
gripper. Each setting is `EXTRACTOR:FEATURES`:
- `mean`: each view's mean token (512 per view), what the toolkit's MLP head reads;
- `keypoints`: the expected image position (x, y) of every channel of the backbone's first two
  stages (48² and 24² maps, 16 + 32 channels) under a spatial softmax, 96 numbers per view:
  coordinates of whatever each channel responds to, which a linear layer can turn into object
  positions;
- `objects`: the object-position MLP of a pretraining run (a training aid, kept in the run's
  `.state`, not shipped) on the primary view's pooled token: where it says the TCP and up to 8
  objects are in the image (18 numbers; the primary view only, the one it was trained on).
EXTRACTOR is `uniact-mini` (pretrained), `uniact-mini-random` (the same network, random weights)
or `run`: the extractor of the pretraining run `--pretrain-run` (needed for `objects`).
Each setting is one training run (seed 0) and `--eval-episodes` closed-loop episodes (seeds 100000..);
finished settings are reused when rerun.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[1]
CAMERAS = ("primary", "wrist")
KEYPOINT_STAGES = (0, 1)
PROPRIO_NOISE = 0.05
FEATURES = ("mean", "keypoints", "objects")
EXTRACTORS = ("uniact-mini", "uniact-mini-random", "run")


def spatial_soft_argmax(maps: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) → (B, 2C): per channel, the softmax-weighted mean x, then y, in [-1, 1]."""
    batch, channels, height, width = maps.shape
    weights = F.softmax(maps.flatten(2), dim=-1).view(batch, channels, height, width)
    xs = torch.linspace(-1.0, 1.0, width).view(1, 1, 1, width)
    ys = torch.linspace(-1.0, 1.0, height).view(1, 1, height, 1)
    return torch.cat([(weights * xs).sum((2, 3)), (weights * ys).sum((2, 3))], dim=1)


@torch.no_grad()
def view_features(backbone, images: torch.Tensor, kind: str, object_head=None) -> torch.Tensor:
    """(B, 3, H, W) images of one view → (B, F) features of that kind (uniact-mini's backbone;
    `objects` needs the run's object-position MLP)."""
    from uniact_adapt.extractors.mini import _network_input

    if kind == "mean":
        return backbone(images[:, None]).tokens[:, 0].mean(dim=1)
    if kind == "objects":
        return object_head(backbone(images[:, None]).pooled)
    x = _network_input(images, backbone.image_size, backbone.widen.weight)
    keypoints = []
    for index in range(max(KEYPOINT_STAGES) + 1):
        x = backbone.stages[index](x)
        if index in KEYPOINT_STAGES:
            keypoints.append(spatial_soft_argmax(x))
    return torch.cat(keypoints, dim=1)


def object_placement_errors(guesses: np.ndarray, dataset: Path, image_size: int) -> dict:
    """Mean and median distance, in pixels of the backbone's input image, between the object MLP's
    guesses (N, 2 · slots), every frame in dataset order, and the dataset's recorded primary-view
    pixels: the TCP slot and the object slots apart, scored as the pretraining card scores them."""
    from uniact_adapt.data.recording import TCP_SLOT
    from uniact_adapt.pretraining.frames import read_frame_vectors
    from uniact_adapt.pretraining.trainer import placement_errors

    values, names = read_frame_vectors(dataset, "observation.pixels.primary")
    pixels = torch.as_tensor(values, dtype=torch.float32).view(len(values), -1, 3)
    tcp_slots = sum(name.endswith(f"{TCP_SLOT}.x") for name in names)
    tcp, objects = placement_errors(torch.as_tensor(guesses).view(len(pixels), -1, 2), pixels, tcp_slots, image_size)
    parts = {"tcp": tcp, "objects": objects}
    return {name: {"mean": round(float(part.mean()), 2), "median": round(float(part.median()), 2)} for name, part in parts.items()}


def run_networks(run: Path):
    """A pretraining run's vision backbone and its object-position MLP (read from the run's training
    state; None where the run did not train one)."""
    from safetensors.torch import load_file

    from uniact_adapt.extractors.registry import load_pretraining_run
    from uniact_adapt.pretraining.trainer import object_mlp
    from uniact_adapt.training.state import load_state_meta

    meta = load_state_meta(run / ".state")
    prefix = "model.object_head."
    tensors = load_file(run / ".state" / meta["tensors"]) if meta else {}
    weights = {k.removeprefix(prefix): v for k, v in tensors.items() if k.startswith(prefix)}
    object_head = None
    if weights:
        object_head = object_mlp(weights["2.bias"].shape[0] // 2).eval()  # the output layer: (x, y) per slot
        object_head.load_state_dict(weights)
    return load_pretraining_run(run).vision_backbone, object_head


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=ROOT / "runs" / "bench-transfer" / "demos_100")
    parser.add_argument("--workspace", type=Path, default=ROOT / "runs" / "bench-transfer" / "airbot")
    parser.add_argument("--settings", nargs="+", default=["uniact-mini:mean", "uniact-mini:keypoints", "uniact-mini-random:keypoints"])
    parser.add_argument("--pretrain-run", type=Path, default=None, help="a finished pretraining run: the `run` extractor")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "vision_bc.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from benchmarks.benchmark_setup import reuse_or_run, workspace_at
    from benchmarks.privileged_bc import CHUNK, EVAL_SEED, TRAIN_STEPS, clamped_chunks, closed_loop_success, train_mlp
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.data.recording import read_info
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.robot.urdf import quiet_c_output
    from uniact_adapt.training.demos import open_demos

    for setting in args.settings:
        extractor_name, _, kind = setting.partition(":")
        if kind not in FEATURES or extractor_name not in EXTRACTORS:
            raise SystemExit(f"setting {setting!r}: give EXTRACTOR:FEATURES, EXTRACTOR one of {EXTRACTORS}, FEATURES one of {FEATURES}")
        if (extractor_name == "run" and args.pretrain_run is None) or (kind == "objects" and extractor_name != "run"):
            raise SystemExit(f"setting {setting!r}: `objects` needs the `run` extractor, and `run` needs --pretrain-run")
    torch.set_num_threads(1)
    workspace = workspace_at(args.workspace, "airbot", interface="abs_joint")
    if not (args.dataset / "meta" / "info.json").exists():
        collect(workspace, args.dataset, CollectConfig(episodes=100, variant="easy", workers=2, cameras=list(CAMERAS)))
    info = read_info(args.dataset)
    with quiet_c_output():
        demos = open_demos(args.dataset, workspace)
    chunks = np.concatenate([clamped_chunks(demos.actions[e]) for e in demos.episodes])
    states = demos.proprio  # episodes are consecutive frames in dataset order, as the chunks
    success, runs = {}, {}

    def run(setting: str) -> dict:
        extractor_name, _, kind = setting.partition(":")
        backbone, object_head = (
            run_networks(args.pretrain_run) if extractor_name == "run" else (load_extractor(extractor_name).vision_backbone, None)
        )
        backbone.eval()
        if kind == "objects" and object_head is None:
            raise SystemExit(f"{args.pretrain_run}: the run trained no object-position MLP (recipe field object_loss_weight)")
        views = CAMERAS[:1] if kind == "objects" else CAMERAS
        per_view = [
            np.concatenate([view_features(backbone, demos.episode_images(e, camera), kind, object_head).numpy() for e in demos.episodes])
            for camera in views
        ]
        predict = train_mlp(np.concatenate([*per_view, states], axis=1), chunks, states.shape[1], PROPRIO_NOISE)
        placement = object_placement_errors(per_view[0], args.dataset, backbone.image_size) if kind == "objects" else None

        def inputs_of(env, observation) -> np.ndarray:
            images = [torch.as_tensor(np.ascontiguousarray(observation.images[c])).permute(2, 0, 1)[None] for c in views]
            return np.concatenate([*(view_features(backbone, view, kind, object_head)[0].numpy() for view in images), observation.state])

        env = workspace.sim_env(info.task, info.variant, cameras=list(CAMERAS))
        try:
            solved = closed_loop_success(env, predict, inputs_of, args.eval_episodes, workspace.task.max_steps)
        finally:
            env.close()
        return {
            "success_rate": solved / args.eval_episodes,
            "solved": solved,
            "episodes": args.eval_episodes,
            "views": list(views),
            "feature_width_per_view": int(per_view[0].shape[1]),
            **({"object_mlp_error_px": placement} if placement else {}),
        }

    for setting in args.settings:
        key = {"setting": setting, "eval_episodes": args.eval_episodes, "dataset": demos.fingerprint}
        if setting.startswith("run:"):
            key["pretrain_run"] = str(args.pretrain_run.resolve())
        runs[setting] = reuse_or_run(args.dataset.parent / "vision_bc" / f"{setting.replace(':', '_')}.json", key, lambda: run(setting))
        success[setting] = runs[setting]["success_rate"]
        results = {
            "success": success,
            "runs": runs,
            "eval_episodes": args.eval_episodes,
            "demos": len(demos.episodes),
            "frames": demos.num_frames,
            "cameras": list(CAMERAS),
            "chunk": CHUNK,
            "proprio_noise": PROPRIO_NOISE,
            "train": {"steps": TRAIN_STEPS, "seed": 0, "hidden": [512, 512], "as": "benchmarks/privileged_bc.py"},
            "seeds": {"demos": "0..99", "eval": f"{EVAL_SEED}.."},
            "command": " ".join(["python -m benchmarks.vision_bc", *sys.argv[1:]]),
            "pretrain_run": None if args.pretrain_run is None else str(args.pretrain_run),
        }
        write_text_atomic(args.results, json.dumps(results, indent=2) + "\n")
        if not args.json:
            print(f"{setting}: {runs[setting]['solved']}/{args.eval_episodes}", flush=True)
    if args.json:
        print(json.dumps(results))


if __name__ == "__main__":
    main()
