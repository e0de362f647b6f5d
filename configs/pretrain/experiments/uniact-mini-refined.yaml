# The run that made the weights shipped on 2026-12-21 (docs/uniact-mini-experiments.md, Head
# refinement): the shipped recipe, in its own run folder. It added to the recipe shipped on
# 2026-12-20 (uniact-mini-shipped-2026-12-20.yaml) a second fixed `lift` dataset for panda
# abs_joint (`lift_extra`, so 600 episodes at seeds 80000-80599 with `lift_more`) and the head
# refinement (`head_refinement`, pretraining/refinement.py): hard u* and plain views, what a policy
# feeds a head. Measured 2026-12-21 (seed 0): data 79.6 min, training 47.2 min, refinement 10 min;
# 215 codes, perplexity 118.1; language test 68% (34/50; 56% with the heads before refinement).
# Data: `.venv/bin/python tools/make_pretrain_data.py --recipe THIS`
# Run: `uniact-adapt pretrain --config THIS`. Paths are relative to this file.
base: ../uniact-mini.yaml
out: ../../../runs/pretrain/uniact-mini-refined
