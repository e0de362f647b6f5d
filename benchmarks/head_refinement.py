"""How long should a pretraining head refine? The language test against `head_refinement` steps.

    python -m benchmarks.head_refinement --pretrain-run runs/pretrain/uniact-mini-refined \\
        --recipe configs/pretrain/experiments/uniact-mini-refined.yaml --steps 5000 10000 20000 40000 \\
        --eval-seed 200000 --results benchmarks/results/head_refinement.json     # choose on other seeds
    python -m benchmarks.head_refinement ... --steps 10000 --eval-seed 100000 \\
        --results benchmarks/results/head_refinement_seed100000.json                 # then score the choice
    python -m benchmarks.head_refinement --pretrain-run RUN --recipe RECIPE --steps 20 --eval-episodes 1 \\
        --work /tmp/refinement-quick --results /tmp/refinement-quick.json             # a quick check

A finished pretraining run keeps its heads as pretraining left them (`.state/unrefined_heads`).
This benchmark refines one domain's head of such a run as the recipe's `head_refinement` phase
does (same inputs, optimizer and seed; only the step count changes, so the recipe's own step
count reproduces the run's refined head) and runs the language test on each: `lift` easy on the
domain's arm and interface, two cubes, only the instruction names the one to lift, scored as
`benchmarks/transfer.py` scores it. Choose a step count on evaluation seeds other than the
language test's (100000), then score the choice on those. Finished heads and evaluations are
reused when rerun.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASK, VARIANT = "lift", "easy"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pretrain-run", type=Path, required=True, help="a finished run whose recipe has `head_refinement`")
    parser.add_argument("--recipe", type=Path, required=True, help="the run's recipe (its domains give the head's frames)")
    parser.add_argument("--domain", default="panda_abs_joint")
    parser.add_argument("--steps", type=int, nargs="+", default=[5_000, 10_000, 20_000, 40_000])
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=200_000, help="first evaluation seed (the language test's: 100000)")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench-head-refinement")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "head_refinement.json")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    from benchmarks.benchmark_setup import instruction_result, repo_relative, reuse_or_run, workspace_for_task
    from uniact_adapt.config import write_text_atomic
    from uniact_adapt.errors import UniactError
    from uniact_adapt.evaluation import evaluate
    from uniact_adapt.extractors.registry import load_extractor
    from uniact_adapt.heads.checkpoint import load_head, save_head
    from uniact_adapt.policy import Policy
    from uniact_adapt.pretraining.config import load_pretrain_config
    from uniact_adapt.pretraining.refinement import UNREFINED_DIR, domain_inputs, domain_seed, mean_loss, refine_head
    from uniact_adapt.pretraining.trainer import STATE_DIR, prepare_domain

    quiet = args.json
    config = load_pretrain_config(args.recipe)
    names = [domain.name for domain in config.domains]
    if args.domain not in names:
        raise SystemExit(f"{args.recipe} has no domain {args.domain!r} ({', '.join(names)})")
    if config.head_refinement is None:
        raise SystemExit(f"{args.recipe} has no `head_refinement`: its run refined no head")
    position = names.index(args.domain)
    unrefined_dir = args.pretrain_run / STATE_DIR / UNREFINED_DIR
    try:
        unrefined = load_head(unrefined_dir, args.domain)
    except UniactError as error:
        raise SystemExit(
            f"{args.pretrain_run}: no unrefined {args.domain} head ({error}); is it a finished run of {args.recipe}?"
        ) from None
    extractor = load_extractor("uniact-mini", checkpoint=args.pretrain_run).eval()
    identity = extractor.identity()  # hashes the weights
    if identity != unrefined.metadata.extractor:
        raise SystemExit(f"{args.pretrain_run}: its extractor is not the one its heads were trained on")
    weights_sha = identity.weights_sha256
    domain_config = config.domains[position]
    target = workspace_for_task(
        args.work / f"language_{args.domain}",
        domain_config.arm,
        interface=domain_config.interface,
        task=TASK,
        variant=VARIANT,
        episodes=args.eval_episodes,
    )

    domain, inputs = None, None
    rows = {}
    for steps in sorted(set(args.steps)):
        settings = config.head_refinement.model_copy(update={"steps": steps})
        heads = args.work / f"{weights_sha[:12]}_{args.domain}" / f"steps_{steps}"
        key = {"extractor_sha256": weights_sha, "domain": args.domain, "refinement": settings.model_dump(mode="json")}

        def refine() -> dict:
            nonlocal domain, inputs
            if domain is None:  # decoded once, on the first head not yet refined
                domain = prepare_domain(config, position, args.recipe, progress=not quiet)
                inputs = domain_inputs(extractor, domain, progress=not quiet)
            head = load_head(unrefined_dir, args.domain).head
            refine_head(head, domain, inputs["train"], settings, domain_seed(config.seed, position), progress=not quiet)
            save_head(heads, args.domain, head, unrefined.metadata)
            return {split: mean_loss(head, domain, inputs[split]) for split in inputs}

        loss = reuse_or_run(heads / "benchmark-refine.json", key, refine)
        report = reuse_or_run(
            heads / f"benchmark-eval-seed{args.eval_seed}.json",
            {**key, "eval_episodes": args.eval_episodes, "eval_seed": args.eval_seed},
            lambda: evaluate(
                Policy.load(target, heads, head_name=args.domain, checkpoint=args.pretrain_run),
                episodes=args.eval_episodes,
                variant=VARIANT,
                seed=args.eval_seed,
                out=heads,
                progress=not quiet,
            ).summary(),
        )
        rows[str(steps)] = {
            **instruction_result(report),
            "train_loss": loss["train"],
            "held_out_loss": loss["validation"],
            "command": f"uniact-adapt eval {target.root} --head {heads} --head-name {args.domain} --checkpoint {args.pretrain_run} "
            f"--episodes {args.eval_episodes} --variant {VARIANT} --seed {args.eval_seed}",
        }

    result = {
        "task": f"{TASK}/{VARIANT} on the {args.domain} domain's arm and interface (two cubes; only the instruction names the one to lift)",
        "pretrain_run": str(args.pretrain_run),
        "recipe": str(args.recipe),
        "extractor_sha256": weights_sha,
        "domain": args.domain,
        "refinement": config.head_refinement.model_dump(mode="json") | {"steps": "varied"},
        "eval_seed": args.eval_seed,
        "chance": 0.5,
        "by_steps": rows,
    }
    write_text_atomic(args.results, json.dumps(repo_relative(result, ROOT), indent=2) + "\n")
    if args.json:
        print(json.dumps(result))
    else:
        for steps, row in rows.items():
            print(
                f"{steps} steps: follows the instruction in {row['follows_instruction']:.0%} "
                f"(CI {row['ci95'][0]:.0%}-{row['ci95'][1]:.0%}), held-out loss {row['held_out_loss']:.4f}"
            )


if __name__ == "__main__":
    main()
