# The run that made the weights shipped since 2026-12-21 (research/uniact-mini-experiments.md, Camera
# jitter of the `lift` episodes): the shipped recipe, in its own run folder. It changed one thing
# in the recipe before it (uniact-mini-refined.yaml): the 600 extra `lift` episodes for panda
# abs_joint, the language test's domain, recorded with 1 cm of camera jitter (what `collect
# --randomize` gives a new robot's demos) in place of the data tool's 3 cm, at the same seeds.
# Measured 2026-12-21 (seed 0): training 41.7 min, refinement 9 min; 207 codes, perplexity 112.6;
# language test 85/100 (67/100 before).
# Data: `.venv/bin/python tools/make_pretrain_data.py --recipe THIS` (the shipped recipe's data)
# Run: `uniact-adapt pretrain --config THIS`. Paths are relative to this file.
base: ../uniact-mini.yaml
out: ../../../runs/pretrain/uniact-mini-lift-demos
