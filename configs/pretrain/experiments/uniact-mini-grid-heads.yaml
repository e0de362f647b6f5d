# An experiment, not shipped (research/uniact-mini-experiments.md, Goal warm-up): the shipped recipe with
# pretraining heads that read each view's 3x3 grid of backbone tokens instead of their mean. On
# the shipped weights the language test's head goes for the named cube in 45/50 but lifts it in
# 16/50, its closest approach 3.6 cm (median), and the object MLP on the pooled token places the
# objects within 3.0 px (mean, of 96; about 2-3 cm on the table): the pooled token may be too
# coarse for a grasp, and a grid keeps where things are in the view. Measured 2026-12-20 (seed 0):
# 196 codes, perplexity 107.0; language test 19/50 (16/50 shipped); frozen transfer pretrained/100
# 58%, backbone_only/100 58% (50% and 44% shipped), all within the noise: not shipped.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: uniact-mini-shipped-2026-12-20.yaml
out: ../../../runs/pretrain/uniact-mini-grid-heads
head: {hidden_sizes: [512, 512], vision_pooling: grid}
