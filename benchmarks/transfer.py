"""Does pretraining transfer? The embedded uniact-mini on AIRBOT, a robot it never saw.

    python -m benchmarks.transfer --json                  # writes benchmarks/results/transfer.json
    python -m benchmarks.transfer --demos 100 20 --eval-episodes 50 --steps 10000 \\
        --backbone-steps 2000 --backbone-batch-size 32 --crop-area 0.8 1             # the defaults
    python -m benchmarks.transfer --json --settings pretrained backbone_only finetuned \\
        --backbone-steps 4000   # the shipped weights' run of 2026-12-18; the random-weight rows carried over
    python -m benchmarks.transfer --settings pretrained backbone_only finetuned --demos 100 20 --backbone-demos 100 \\
        --backbone-steps 4000 --pretrain-run runs/pretrain/uniact-mini-object-positions \\
        --results benchmarks/results/transfer_object_positions.json   # an experiment, shipped for the run (research/uniact-mini-experiments.md)
    python -m benchmarks.transfer --demos 4 --eval-episodes 1 --steps 20 --backbone-steps 3 --language-episodes 1 \\
        --work /tmp/transfer-quick --results /tmp/transfer-quick.json             # a quick check

AIRBOT `stack_cube` easy, `abs_joint`, an MLP head trained in these settings, at each demo count
(the first N episodes of one seeded collection, with the workspace's DART noise: 1 cm since
2026-12-23, plain before; rows carried over from earlier runs keep the demos they had, and each
row records its demos' noise as `demos_dart_noise`, null for rows from before that field, made
on plain demos):

- `pretrained`: frozen uniact-mini, u* and its frozen vision backbone (`--frozen-vision-backbone`);
- `backbone_only`: the same frozen vision backbone, u* replaced by zeros (`--no-universal-action`):
  what the universal action adds;
- `pretrained_u_dropout`: `pretrained` with the u* of a random `U_DROPOUT` of each training batch
  zeroed (`--universal-action-dropout`), so the head cannot learn the demos through u* alone;
- `random_frozen`: the same networks with random weights, frozen (`--extractor uniact-mini-random`):
  what pretraining adds at all, at the cost of a frozen run;
- `finetuned`: the official fast-adaptation recipe and the toolkit's default (head.yaml
  `vision_backbone: trained`): extractor and codebook frozen (u* as in `pretrained`), a copy of
  the pretrained vision backbone trained with the head on augmented images;
- `scratch`: the same backbone architecture randomly initialized and trained with the head on
  augmented images (`--extractor uniact-mini-random --train-vision-backbone --no-universal-action`):
  no pretraining at all;
- `pretrained_crops`, `backbone_only_crops`: `pretrained` and `backbone_only` with the head trained
  on 16 cached crops of every frame besides the frame (`--feature-crops 16`, the crops of
  `--crop-area`): augmentation as the trained backbones get it, with everything still frozen.
- `pretrained_view_mean_crops`, `backbone_only_view_mean_crops`: the `_crops` settings with the
  head reading each view's mean token instead of the mean of both views (`mlp.vision_pooling:
  view_mean` in the head.yaml of a copy of the AIRBOT workspace, `airbot_view_mean`).

The two settings that train a backbone share their own budget, by default the one `train` gives
a trained backbone (`--backbone-steps`, `--backbone-batch-size`: a backbone step of batch 32
costs about 14 cached-feature steps of batch 128 on 2 cores, docs/training.md) and crops
that keep at least 80% of the image (`--crop-area`, the `_crops` settings' crops too), since the
camera is fixed and the targets are absolute joint positions.

The head is the AIRBOT workspace's default (`new-robot airbot`: the closed-loop MLP recipe, every
camera and proprio in, trained with the default proprio noise).

Language: a two-cube task where only the instruction names the cube (`lift` easy, on a
pretraining domain), run with the pretrained model and its own pretraining head (shipped in the
package beside the weights, or in the shipped run's folder for weights shipped without); an episode
counts as following the instruction when the named cube is lifted and the other stays down.

Universal action (`universal_action`): the same question on the held-out AIRBOT, with a new head.
On `stack_cube` a head can read the phase from proprio, so u* is redundant there; on `lift` easy
(two cubes of different colours at random places) only the instruction says which cube to lift.
100 demos (seeds 0-99), the workspace's default head trained with u* (`with_u`), with u*
dropout as `pretrained_u_dropout` (`with_u_dropout`) and with `--no-universal-action`
(`without_u`) at the `pretrained` budget, 50 episodes each, scored as following the
instruction (the named cube lifted, the other left down). `--universal-action-only` runs just this
test, the other rows carried over; `--universal-action-episodes 0` leaves it out (carried over).

Codebook usage is the model card's (held-out pretraining frames), plus the codes the AIRBOT demos
use. Everything resumes when rerun: finished heads and evaluations are reused.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASK, VARIANT, INTERFACE = "stack_cube", "easy", "abs_joint"
FEATURE_CROPS = 16
# The fraction of training samples whose u* the `_u_dropout` settings zero (`--universal-action-dropout`).
U_DROPOUT = 0.5
SETTINGS = {
    "pretrained": {"extractor": "uniact-mini", "train": {}, "flags": ""},
    "backbone_only": {"extractor": "uniact-mini", "train": {"universal_action": False}, "flags": " --no-universal-action"},
    "pretrained_u_dropout": {
        "extractor": "uniact-mini",
        "train": {"universal_action_dropout": U_DROPOUT},
        "flags": f" --universal-action-dropout {U_DROPOUT}",
    },
    "random_frozen": {"extractor": "uniact-mini-random", "train": {}, "flags": ""},
    "finetuned": {"extractor": "uniact-mini", "train": {"train_vision_backbone": True}, "flags": " --train-vision-backbone"},
    "scratch": {
        "extractor": "uniact-mini-random",
        "train": {"universal_action": False, "train_vision_backbone": True},
        "flags": " --train-vision-backbone --no-universal-action",
    },
    "pretrained_crops": {
        "extractor": "uniact-mini",
        "train": {"feature_crops": FEATURE_CROPS},
        "flags": f" --feature-crops {FEATURE_CROPS}",
    },
    "backbone_only_crops": {
        "extractor": "uniact-mini",
        "train": {"universal_action": False, "feature_crops": FEATURE_CROPS},
        "flags": f" --no-universal-action --feature-crops {FEATURE_CROPS}",
    },
}
# head.yaml `mlp:` changes of a setting's "head", each trained in its own copy of the AIRBOT workspace.
HEAD_VARIANTS = {"view_mean": {"vision_pooling": "view_mean"}}
SETTINGS |= {f"{base}_view_mean_crops": {**SETTINGS[f"{base}_crops"], "head": "view_mean"} for base in ("pretrained", "backbone_only")}
LANGUAGE_TASK = "lift"


def main() -> None:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # before anything imports huggingface_hub
    from uniact_adapt.training.trainer import TRAINED_BACKBONE_MLP

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-transfer")
    parser.add_argument("--demos", type=int, nargs="+", default=[100, 20])
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument(
        "--backbone-steps", type=int, default=TRAINED_BACKBONE_MLP["steps"], help="steps of the settings that train a backbone"
    )
    parser.add_argument("--backbone-batch-size", type=int, default=TRAINED_BACKBONE_MLP["batch_size"])
    parser.add_argument(
        "--backbone-demos", type=int, nargs="+", help="demo counts of the settings that train a backbone (default: --demos)"
    )
    parser.add_argument(
        "--crop-area",
        type=float,
        nargs=2,
        default=TRAINED_BACKBONE_MLP["crop_area"],
        help="crops of the settings that train a backbone, and of the cached crops of the _crops settings",
    )
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--language-domain", default="panda_abs_joint", help="pretraining domain whose head runs the language test")
    parser.add_argument("--language-episodes", type=int, default=50)
    parser.add_argument(
        "--pretrain-run",
        type=Path,
        default=ROOT / "runs" / "pretrain" / "uniact-mini",
        help="the finished pretraining run that was shipped: its heads run the language test where the "
        "package ships none (weights shipped before 2026-12-20)",
    )
    parser.add_argument(
        "--universal-action-episodes", type=int, default=50, help="episodes per head of the universal-action test (0: leave it out)"
    )
    parser.add_argument("--universal-action-demos", type=int, default=100)
    parser.add_argument("--universal-action-only", action="store_true", help="run only the universal-action test")
    parser.add_argument("--workers", type=int, default=2, help="collection and evaluation processes")
    parser.add_argument("--collect-only", action="store_true", help="only collect the demos (they need no extractor)")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "transfer.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from benchmarks.benchmark_setup import instruction_result, repo_relative, reuse_or_run, workspace_for_task
    from uniact_adapt.collect import CollectConfig, collect
    from uniact_adapt.config import dump_model, write_text_atomic
    from uniact_adapt.errors import UniactError
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import EMBEDDED_HEADS, EMBEDDED_WEIGHTS, load_extractor
    from uniact_adapt.policy import Policy
    from uniact_adapt.pretraining.card import codebook_usage
    from uniact_adapt.training import feature_cache
    from uniact_adapt.training.demos import open_demos
    from uniact_adapt.training.trainer import TrainConfig, train_head
    from uniact_adapt.workspace import HEAD_FILE, load_workspace

    quiet = args.json

    def workspace(name: str, robot: str, interface: str, task: str):
        return workspace_for_task(args.work / name, robot, interface=interface, task=task, variant=VARIANT, episodes=args.eval_episodes)

    airbot = workspace("airbot", "airbot", INTERFACE, TASK)
    runs = {}

    def airbot_with_head(variant: str | None):
        """The AIRBOT workspace, or for a head variant a copy of it whose head.yaml has the variant's `mlp:` changes."""
        if variant is None:
            return airbot
        copy = workspace(f"airbot_{variant}", "airbot", INTERFACE, TASK)
        head = airbot.head.model_copy(update={"mlp": airbot.head.mlp.model_copy(update=HEAD_VARIANTS[variant])})
        if copy.head != head:
            write_text_atomic(copy.root / HEAD_FILE, dump_model(head, f"The AIRBOT workspace's head with mlp: {HEAD_VARIANTS[variant]}."))
            copy = load_workspace(copy.root)
        return copy

    def collect_command(count: int) -> str:
        return (
            f"uniact-adapt collect {airbot.root} --episodes {count} --variant {VARIANT} --cameras {','.join(airbot.head.cameras)} "
            f"--out {args.work / f'demos_{count}'}  # seeds 0..{count - 1}"
        )

    for count in [] if args.universal_action_only else args.demos:  # demos first: they need no extractor
        demos = args.work / f"demos_{count}"
        collect(
            airbot,
            demos,
            CollectConfig(episodes=count, variant=VARIANT, workers=args.workers, cameras=airbot.head.cameras),
            resume=demos.exists(),
            progress=not quiet,
        )
    if args.collect_only:
        return
    if not EMBEDDED_WEIGHTS.is_file():
        raise SystemExit("no embedded uniact-mini: run `uniact-adapt pretrain --config configs/pretrain/uniact-mini.yaml --ship` first")
    extractors = {name: load_extractor(name) for name in {SETTINGS[s]["extractor"] for s in args.settings}}
    mini = extractors.get("uniact-mini") or load_extractor("uniact-mini")
    # Weights fingerprints, hashed once: reused heads, carried rows and the feature cache are keyed by them.
    weights_sha = {name: extractor.identity().weights_sha256 for name, extractor in {**extractors, "uniact-mini": mini}.items()}
    card = json.loads(EMBEDDED_WEIGHTS.with_suffix(".json").read_text())["card"]
    language = None

    def language_heads() -> Path | None:
        """The folder holding the language test's pretraining head: the package's, else the shipped run's."""
        return next(
            (folder for folder in (EMBEDDED_HEADS, args.pretrain_run / "heads") if (folder / f"{args.language_domain}.json").is_file()),
            None,
        )

    def adapt(setting: str, count: int) -> None:
        spec, demos = SETTINGS[setting], args.work / f"demos_{count}"
        head_changes = HEAD_VARIANTS[spec["head"]] if "head" in spec else None
        target = airbot_with_head(spec.get("head"))
        heads = args.work / "heads" / f"{setting}_{count}"
        trains_backbone = _trains_backbone(setting)
        crops = trains_backbone or bool(spec["train"].get("feature_crops"))
        budget = {"steps": args.backbone_steps, "batch_size": args.backbone_batch_size} if trains_backbone else {"steps": args.steps}
        config = TrainConfig(**budget, **spec["train"], **({"crop_area": tuple(args.crop_area)} if crops else {}))
        # The weights' fingerprint too: a newly shipped uniact-mini must not reuse heads trained on the last one.
        settings = {
            "demos": count,
            "extractor": spec["extractor"],
            "extractor_sha256": weights_sha[spec["extractor"]],
            "train": config.model_dump(mode="json"),
            **({"head": head_changes} if head_changes else {}),
        }
        flags = (
            spec["flags"]
            + (f" --batch-size {config.batch_size}" if trains_backbone else "")
            + (f" --crop-area {config.crop_area[0]} {config.crop_area[1]}" if crops else "")
        )

        def train() -> dict:
            return train_head(
                target, demos, heads, extractors[spec["extractor"]], config, resume=heads.exists(), progress=not quiet
            ).to_json()

        def run_eval() -> dict:
            return evaluate(
                Policy.load(target, heads),
                episodes=args.eval_episodes,
                variant=VARIANT,
                seed=target.task.seed,
                out=heads,
                progress=not quiet,
            ).summary()

        trained = reuse_or_run(heads / "benchmark-train.json", settings, train, folder=heads)
        report = reuse_or_run(heads / "benchmark-eval.json", {**settings, "eval_episodes": args.eval_episodes}, run_eval)
        runs[f"{setting}/{count}"] = {
            "success_rate": report["success_rate"],
            "ci95": report["ci95"],
            "episodes": report["episodes"],
            "train_seconds": trained["train_seconds"],
            "cache_seconds": trained["cache_seconds"],
            "validation_loss": trained["validation_loss"],
            "results_file": report["results_file"],
            "steps": config.steps,
            "batch_size": config.batch_size,
            "demos_dart_noise": airbot.task.dart_noise,
            "commands": [
                collect_command(count),
                *([f"cp -r {airbot.root} {target.root}  # then in head.yaml, mlp: {head_changes}"] if head_changes else []),
                f"uniact-adapt train {target.root} --dataset {demos} --extractor {spec['extractor']} "
                f"--steps {config.steps} --seed 0 --out {heads}{flags}",
                f"uniact-adapt eval {target.root} --head {heads} --episodes {args.eval_episodes} "
                f"--variant {VARIANT} --seed {target.task.seed}",
            ],
        }

    def universal_action_test() -> dict:
        """A new AIRBOT head with and without u* on a task where only the instruction names the cube."""
        target = workspace("universal_action_airbot", "airbot", INTERFACE, LANGUAGE_TASK)
        demos = args.work / f"universal_action_demos_{args.universal_action_demos}"
        collect(
            target,
            demos,
            CollectConfig(episodes=args.universal_action_demos, variant=VARIANT, workers=args.workers, cameras=target.head.cameras),
            resume=demos.exists(),
            progress=not quiet,
        )
        rows, commands = (
            {},
            [
                f"uniact-adapt collect {target.root} --episodes {args.universal_action_demos} --variant {VARIANT} "
                f"--cameras {','.join(target.head.cameras)} --out {demos}  # seeds 0..{args.universal_action_demos - 1}"
            ],
        )
        for key, setting in (("with_u", "pretrained"), ("with_u_dropout", "pretrained_u_dropout"), ("without_u", "backbone_only")):
            spec, heads = SETTINGS[setting], args.work / "universal_action_heads" / key
            config = TrainConfig(steps=args.steps, **spec["train"])
            settings = {
                "demos": args.universal_action_demos,
                "task": LANGUAGE_TASK,
                "extractor_sha256": weights_sha["uniact-mini"],
                "train": config.model_dump(mode="json"),
            }
            reuse_or_run(
                heads / "benchmark-train.json",
                settings,
                lambda: train_head(target, demos, heads, mini, config, resume=heads.exists(), progress=not quiet).to_json(),
                folder=heads,
            )
            report = reuse_or_run(
                heads / "benchmark-eval.json",
                {**settings, "eval_episodes": args.universal_action_episodes},
                lambda: evaluate(
                    Policy.load(target, heads),
                    episodes=args.universal_action_episodes,
                    variant=VARIANT,
                    seed=target.task.seed,
                    out=heads,
                    progress=not quiet,
                    workers=args.workers,
                ).summary(),
            )
            rows[key] = instruction_result(report)
            commands += [
                f"uniact-adapt train {target.root} --dataset {demos} --extractor uniact-mini --steps {config.steps} --seed 0 "
                f"--out {heads}{spec['flags']}",
                f"uniact-adapt eval {target.root} --head {heads} --episodes {args.universal_action_episodes} --variant {VARIANT} "
                f"--seed {target.task.seed} --workers {args.workers}",
            ]
        return {
            **rows,
            "task": f"airbot {LANGUAGE_TASK}/{VARIANT}, {INTERFACE} (two cubes; only the instruction names the one to lift)",
            "episodes": args.universal_action_episodes,
            "demos": args.universal_action_demos,
            "chance": 0.5,
            "commands": commands,
        }

    def language_test() -> dict:
        """The pretraining head of one domain on a task where only the instruction names the cube."""
        domain = next((d for d in card["data_mix"]["domains"] if d["name"] == args.language_domain), None)
        if domain is None:
            raise UniactError(f"uniact-mini was not pretrained on domain {args.language_domain!r}")
        heads = language_heads()
        target = workspace(f"language_{args.language_domain}", domain["arm"], domain["interface"], LANGUAGE_TASK)
        out = args.work / "language"

        def run_language() -> dict:
            policy = Policy.load(target, heads, head_name=args.language_domain)
            return evaluate(
                policy, episodes=args.language_episodes, variant=VARIANT, seed=target.task.seed, videos=2, out=out, progress=not quiet
            ).summary()

        report = reuse_or_run(
            out / "benchmark-eval.json",
            {"domain": args.language_domain, "extractor": weights_sha["uniact-mini"], "episodes": args.language_episodes},
            run_language,
        )
        return {
            "task": f"{LANGUAGE_TASK}/{VARIANT} (two cubes; only the instruction names the one to lift)",
            "domain": args.language_domain,
            **instruction_result(report),
            "chance": 0.5,
            "videos": report["videos"],
            "commands": [
                f"uniact-adapt eval {target.root} --head {heads} --head-name {args.language_domain} "
                f"--episodes {args.language_episodes} --variant {VARIANT} --seed {target.task.seed} --video 2"
            ],
        }

    codes_found: dict = {}

    def airbot_codes() -> dict | None:
        """Codes the pretrained extractor picks on the AIRBOT demos (a robot it never saw), from the
        feature cache once a pretrained run has built it."""
        demos_folder = args.work / f"demos_{max(args.demos)}"
        if not codes_found and demos_folder.exists():
            airbot_demos = open_demos(demos_folder, airbot, airbot.interface())
            key, description = feature_cache.cache_key(
                feature_cache.extractor_inputs(mini, weights_sha["uniact-mini"]),
                airbot_demos,
                airbot.head,
                feature_cache.vision_mode(airbot.head, False),
            )
            cached = feature_cache.load_cached(key, description, feature_cache.cache_dir())
            if cached is not None:
                codes_found.update(codebook_usage(cached.codes.numpy()).to_json())
        return codes_found or None

    # Rows of the results file that this run does not make (settings, demo counts or the language test
    # left out, e.g. for want of time or of the pretraining run) stay, marked as carried over, where
    # they were measured on the same task, budget and head (fields added since at defaults) and, unless
    # their setting starts from random weights, on the same pretrained weights.
    earlier = json.loads(args.results.read_text()) if args.results.is_file() else {}
    head_now = airbot.head.model_dump(mode="json", exclude={"act"})
    task_label = f"airbot {TASK} {VARIANT}, {INTERFACE}, MLP head"
    same_task = (
        earlier.get("steps") == args.steps and earlier.get("task") == task_label and _fields_agree(earlier.get("head", {}), head_now)
    )
    same_weights = earlier.get("extractor_sha256") == weights_sha["uniact-mini"]
    carried_label = "measured by an earlier run of this benchmark on the same weights, task and head"
    carried_random_label = "measured by an earlier run of this benchmark on the same task and head; random weights, whatever is shipped"

    def carried_row(key: str, row: dict) -> dict | None:
        setting = key.split("/")[0]
        if setting not in SETTINGS or not same_task:
            return None
        # Rows from before their demos' DART noise was recorded say None: those runs collected plain demos.
        row = {**row, "demos_dart_noise": row.get("demos_dart_noise")}
        if same_weights:
            return {**row, "carried_over": row.get("carried_over", carried_label)}
        if SETTINGS[setting]["extractor"] == "uniact-mini-random":
            return {**row, "carried_over": carried_random_label}
        return None

    def codes_on_most_frames() -> dict | None:
        """This run's AIRBOT codes, or the results file's where this run has none or counted fewer frames
        (a run of 20 demos only)."""
        codes, kept = airbot_codes(), earlier.get("codebook_airbot_demos") if same_weights else None
        if kept and (codes is None or kept["frames"] > codes["frames"]):
            return {**kept, "carried_over": kept.get("carried_over", carried_label)}
        return codes

    def with_carried(rows: dict) -> dict:
        kept = {key: carried_row(key, row) for key, row in earlier.get("runs", {}).items() if key not in rows}
        return {**rows, **{key: row for key, row in kept.items() if row is not None}}

    def write_results() -> None:
        """After every run, so that a long benchmark reports what it has so far."""
        all_runs = with_carried(runs)
        result = repo_relative(
            {
                "success": {key: row["success_rate"] for key, row in all_runs.items()},
                "runs": all_runs,
                "codes_used": card["codebook"]["codes_used"],
                "perplexity": card["codebook"]["perplexity"],
                "codebook_airbot_demos": codes_on_most_frames(),
                "language": language,
                "universal_action": universal_action,
                "extractor_sha256": weights_sha["uniact-mini"],
                "task": task_label,
                "head": head_now,
                "steps": args.steps,
                "eval_episodes": args.eval_episodes,
                "seeds": {"demos": "0..N-1", "eval": f"{airbot.task.seed}..", "training": 0},
                # Every row's commands (collect, train, eval), a carried row's with it.
                "commands": list(
                    dict.fromkeys(
                        [command for row in all_runs.values() for command in row["commands"]]
                        + (language or {}).get("commands", [])
                        + (universal_action or {}).get("commands", [])
                    )
                ),
            },
            ROOT,
        )
        write_text_atomic(args.results, json.dumps(result, indent=2) + "\n")
        if not quiet:
            print(f"{args.results}: {json.dumps(result['success'])}")

    def carried(key: str) -> dict | None:
        """The results file's `key` measured on the same weights, marked as carried over; None without one."""
        if earlier.get(key) and same_weights:
            return {**earlier[key], "carried_over": earlier[key].get("carried_over", carried_label)}
        return None

    def language_result() -> dict | None:
        """The language test; where it is left out (`--language-episodes 0`) or its pretraining head is
        neither shipped nor on this machine, the results file's earlier measurement of the same
        weights, marked as carried over."""
        if args.language_episodes and language_heads() is not None:
            return language_test()
        kept = carried("language")
        if kept is None and args.language_episodes:
            print(
                f"language test skipped: no {args.language_domain} head in {EMBEDDED_HEADS} or {args.pretrain_run / 'heads'}",
                file=sys.stderr,
            )
        return kept

    def universal_action_result() -> dict | None:
        """The universal-action test, or where it is left out the results file's measurement on the same weights."""
        return universal_action_test() if args.universal_action_episodes else carried("universal_action")

    universal_action = None
    if args.universal_action_only:
        language = carried("language")
        universal_action = universal_action_result()
        write_results()
        print(args.results.read_text() if quiet else json.dumps(universal_action, indent=2))
        return
    if not args.universal_action_episodes:
        universal_action = universal_action_result()
    if not args.language_episodes:  # carried over from the start, so that every write of the results keeps it
        language = language_result()
    # Cheapest first: frozen-extractor heads train in seconds; a trained backbone takes the whole budget.
    for setting in args.settings:
        if _trains_backbone(setting) and args.language_episodes and language is None:
            language = language_result()
            write_results()
        for count in (args.backbone_demos or args.demos) if _trains_backbone(setting) else args.demos:
            adapt(setting, count)
            write_results()
    if language is None:
        language = language_result()
    if universal_action is None:
        universal_action = universal_action_result()
    write_results()
    if quiet:
        print(args.results.read_text())


def _trains_backbone(setting: str) -> bool:
    return SETTINGS[setting]["train"].get("train_vision_backbone", False)


def _fields_agree(earlier, now) -> bool:
    """Whether every field of `earlier` (nested) has the same value in `now`: fields added since are ignored."""
    if isinstance(earlier, dict):
        return isinstance(now, dict) and all(key in now and _fields_agree(value, now[key]) for key, value in earlier.items())
    return earlier == now


if __name__ == "__main__":
    main()
