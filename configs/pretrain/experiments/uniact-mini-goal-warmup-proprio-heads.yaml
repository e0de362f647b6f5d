# An experiment (research/uniact-mini-experiments.md, Goal warm-up): the goal warm-up recipe with closed-loop
# pretraining heads like the ones new robots get (those of uniact-mini-proprio-heads.yaml: 512-512
# with proprio, noise 0.05, 16-step chunks, ensembled; crops of 80-100%). On the goal warm-up
# run's frozen extractor such a head, trained on 200 `lift` demos, lifted the named cube in 22/50
# and went for it in 46/50, where its paper-style pretraining head lifted none: the language test
# runs a pretraining head, so the heads pretraining trains must work in closed loop.
# Measured 2026-12-19: its panda_abs_joint head still lifts the named cube in 0/50 (goes for it in 32/50);
# frozen AIRBOT transfer (pretrained/100) 42%. With 300 more `lift` episodes for that head it
# became the shipped recipe (../uniact-mini.yaml, 2026-12-20).
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: uniact-mini-goal-warmup.yaml
out: ../../../runs/pretrain/uniact-mini-goal-warmup-proprio-heads
head: {hidden_sizes: [512, 512]}
chunk_length: 16
use_proprio: true
proprio_noise: 0.05
execution: ensemble
crop_area: [0.8, 1.0]
