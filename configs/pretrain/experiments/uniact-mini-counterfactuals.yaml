# An experiment (README, uniact-mini): the shipped recipe, its goal-position term also trained on
# counterfactual instructions (pretraining/counterfactuals.py): the same frame with another cube
# named, whose place is then the goal, so that u* must read the colour word.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: ../uniact-mini.yaml
out: ../../../runs/pretrain/uniact-mini-counterfactuals
goal_counterfactual_share: 0.5
