# An experiment, not shipped (research/uniact-mini-experiments.md): the recipe shipped before 2026-12-18 (
# uniact-mini-shipped-2026-12-18.yaml without the object- and goal-position terms, codebook usage weight 0.02) with
# closed-loop pretraining heads (512-512, proprio with noise 0.05, 16-step chunks, ensembled) and
# crops of 80-100%. Measured on 2026-12-17: 62 codes on held-out frames (perplexity 38.1); a frozen
# head on AIRBOT stack_cube 34% with 100 demos and 16% with 20 (benchmarks/results/
# transfer_proprio_heads.json), against the then shipped model's 22% and 4%.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: uniact-mini-shipped-2026-12-18.yaml
out: ../../../runs/pretrain/uniact-mini-proprio-heads
object_loss_weight: 0.0
goal_loss_weight: 0.0
codebook_usage_weight: 0.02
# Heads built like the closed-loop MLP recipe that new robots get (`new-robot`: 512-512, proprio with
# noise 0.05, 16-step chunks, ensembled): with the arm's pose an input, the backbone's loss is
# earned by showing where the objects are, which is what carries over to an arm it never saw.
head: {hidden_sizes: [512, 512]}
chunk_length: 16
use_proprio: true
proprio_noise: 0.05
execution: ensemble
# Crops that keep 80-100% of the image (official: 50-100%), as `train --train-vision-backbone`
# uses on AIRBOT: the targets are absolute, so large crops move the objects while the action stays.
crop_area: [0.8, 1.0]
