# An experiment (README, uniact-mini): the shipped recipe plus the object-position term. A small MLP
# on the backbone's pooled token (what a new robot's MLP head reads) learns where the arm's TCP
# and the task's objects are in the image, so that a frozen backbone says where things are.
# Measured on 2026-12-18: 61 codes on held-out frames (perplexity 38.1, under the issue's 64, so
# not shipped); a frozen head on AIRBOT stack_cube 36% with 100 demos (44% without u*) and 10% with
# 20 (benchmarks/results/transfer_object_positions.json), against the shipped model's 22% and 4%.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data (recorded with
# observation.pixels.primary by `tools/make_pretrain_data.py`). Paths are relative to this file.
base: ../uniact-mini.yaml
out: ../../../runs/pretrain/uniact-mini-object-positions
object_loss_weight: 1.0
