# An experiment, not shipped (research/uniact-mini-experiments.md): the 2026-12-18 recipe's object-position term with
# the codebook usage weight it first ran with (0.02). Measured on 2026-12-18: 61 codes on held-out
# frames (perplexity 38.1, under the issue's 64); a frozen head on AIRBOT stack_cube 36% with 100
# demos (44% without u*) and 10% with 20 (benchmarks/results/transfer_object_positions.json).
# The recipe shipped next raised the usage weight to 0.05 (76 codes); the one after added the goal-position term.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: uniact-mini-shipped-2026-12-18.yaml
out: ../../../runs/pretrain/uniact-mini-object-positions
codebook_usage_weight: 0.02
goal_loss_weight: 0.0
