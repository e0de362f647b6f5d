# An experiment (README, uniact-mini): the counterfactual recipe (uniact-mini-counterfactuals.yaml)
# with a goal warm-up first: 6000 steps of the goal term alone on the first 8 frames of every
# training episode, half of them with a counterfactual instruction, which the grounding probe
# (benchmarks/grounding_probe.py) showed gets u* past the plateau (4000 such steps: the goal MLP
# nearer the named cube on 71% of held-out first frames); then the shipped recipe's 11000 steps.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: uniact-mini-counterfactuals.yaml
out: ../../../runs/pretrain/uniact-mini-goal-warmup
goal_warmup_steps: 6000
