#!/usr/bin/env bash
# The u* dropout screens of research/log.md (2026-12-24, issue 40), through the CLI only, on the
# transfer benchmark's AIRBOT workspaces and demos (`python -m benchmarks.transfer` makes them):
# `stack_cube` (runs/bench-transfer/airbot, demos_N: 1 cm DART, seeds 0..N-1) or its universal-action
# test's `lift` (two cubes, the instruction names one: universal_action_airbot,
# universal_action_demos_100). The workspace's default head is trained with
# `--universal-action-dropout P --seed 0` on the frozen backbone (frozen) or with it (trained),
# then evaluated on 50 episodes from task.yaml's seed 100000.
#
#     research/probes/u_dropout.sh P DEMOS BACKBONE [TASK]     # TASK: stack_cube (default) or lift
#     research/probes/u_dropout.sh 0.5 100 frozen
#     research/probes/u_dropout.sh 0.5 100 frozen lift
#
# Heads go to runs/u-dropout/.
set -euo pipefail
dropout=${1:?P} demos=${2:?DEMOS} backbone=${3:?BACKBONE (frozen or trained)} task=${4:-stack_cube}
case $backbone in
  frozen) flag=--frozen-vision-backbone ;;
  trained) flag=--train-vision-backbone ;;
  *) echo "BACKBONE is frozen or trained, not $backbone" >&2; exit 2 ;;
esac
case $task in
  stack_cube) ws=runs/bench-transfer/airbot data=runs/bench-transfer/demos_$demos ;;
  lift) ws=runs/bench-transfer/universal_action_airbot data=runs/bench-transfer/universal_action_demos_$demos ;;
  *) echo "TASK is stack_cube or lift, not $task" >&2; exit 2 ;;
esac
cd "$(dirname "$0")/../.."
U=".venv/bin/python -m uniact_adapt_cli.main"
heads=runs/u-dropout/${task}_${backbone}_${demos}_p$dropout
$U train $ws --dataset $data $flag --universal-action-dropout $dropout --seed 0 --out $heads --json
$U eval $ws --head $heads --episodes 50 --workers 2 --json
