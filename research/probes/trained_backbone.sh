#!/usr/bin/env bash
# The trained-backbone screens of research/log.md (2026-12-24, issue 40), through the CLI only:
# the default abs_joint AIRBOT workspace, 200 DART demos of the variant (seeds 0-199, the
# adaptation benchmark's), `train --train-vision-backbone --batch-size 32 --crop-area 0.8 1.0
# --seed 0`, then 50 eval episodes from task.yaml's seed 100000.
#
#     research/probes/trained_backbone.sh VARIANT STEPS [START]   # START: pretrained (default) or scratch
#     research/probes/trained_backbone.sh hard 4000               # 90% (log.md)
#     research/probes/trained_backbone.sh hard 4000 scratch       # random start, no u*: 56%
#     research/probes/trained_backbone.sh easy 1000               # 72%;  easy 2000: 86%;  hard 2000: 72%
#
# Everything goes to runs/trained-backbone/; the demos of a variant are collected once (--resume).
set -euo pipefail
variant=${1:?VARIANT (easy or hard)} steps=${2:?STEPS} start=${3:-pretrained}
case $start in
  pretrained) extractor=(--extractor uniact-mini) ;;
  scratch) extractor=(--extractor uniact-mini-random --no-universal-action) ;;
  *) echo "START is pretrained or scratch, not $start" >&2; exit 2 ;;
esac
cd "$(dirname "$0")/../.."
U=".venv/bin/python -m uniact_adapt_cli.main"
work=runs/trained-backbone
ws=$work/airbot_$variant
[ -f $ws/robot.yaml ] || $U new-robot airbot --interface abs_joint --out $ws
sed -i "s/^variant: .*/variant: $variant/" $ws/task.yaml
$U collect $ws --episodes 200 --variant $variant --workers 2 --cameras primary,wrist --out $work/demos_$variant --resume
heads=$work/heads_${variant}_${steps}_$start
$U train $ws --dataset $work/demos_$variant "${extractor[@]}" --steps $steps --seed 0 --train-vision-backbone \
  --batch-size 32 --crop-area 0.8 1.0 --out $heads --json
$U eval $ws --head $heads --episodes 50 --variant $variant --workers 2 --json
