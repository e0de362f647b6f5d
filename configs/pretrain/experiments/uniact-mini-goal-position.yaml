# An experiment (README, uniact-mini): the shipped recipe plus the goal-position term, an MLP on u*
# that says where the instruction's object is in the image. The heads' other inputs are
# language-free, so u* is their only way to know which cube "lift the red cube" names; the
# language test (two cubes, the instruction picks one) chose the named cube at chance without it.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
base: ../uniact-mini.yaml
out: ../../../runs/pretrain/uniact-mini-goal-position
goal_loss_weight: 1.0
