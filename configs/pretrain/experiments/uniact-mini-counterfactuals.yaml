# An experiment, not shipped (research/uniact-mini-experiments.md): the recipe shipped on 2026-12-18, its goal-position term also
# trained on counterfactual instructions (pretraining/counterfactuals.py): the same frame with
# another cube named, whose place is then the goal, so that u* must read the colour word.
# Measured on 2026-12-18 (59.6 min at two threads): 134 codes on held-out frames (perplexity 75.6),
# but the goal MLP, from hard u*, nearer the named object on only 41% of held-out first frames
# (chance), 12.0 px mean error (7.0 px for the run then shipped): still on the plateau that
# benchmarks/grounding_probe.py shows through the codebook (2000 steps of the goal term alone
# learn nothing, 4000 reach 71% on held-out first frames).
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: uniact-mini-shipped-2026-12-18.yaml
out: ../../../runs/pretrain/uniact-mini-counterfactuals
goal_counterfactual_share: 0.5
