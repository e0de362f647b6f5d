# An experiment, not shipped (research/uniact-mini-experiments.md, Goal warm-up): the counterfactual recipe
# (uniact-mini-counterfactuals.yaml) with a goal warm-up first: 6000 steps of the goal term alone
# on the first 8 frames of every training episode, half of them with a counterfactual
# instruction, as benchmarks/grounding_probe.py trains; then the base recipe's 11000 steps.
# Measured on 2026-12-18 (71.8 min at two threads): the goal MLP, from hard u*, nearer the named
# cube on 78% of held-out first frames (41% without the warm-up), 185 codes on held-out frames
# (perplexity 87.2); but the language test 0/50 (its head goes nearer the named cube in 32/50 and
# hardly leaves home) and the frozen AIRBOT transfer 44% with 100 demos (56% then shipped).
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: uniact-mini-counterfactuals.yaml
out: ../../../runs/pretrain/uniact-mini-goal-warmup
goal_warmup_steps: 6000
