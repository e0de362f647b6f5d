# An experiment (README, uniact-mini): the shipped recipe plus the object-position term. A small MLP
# on the backbone's pooled token (what a new robot's MLP head reads) learns where the arm's TCP
# and the task's objects are in the image, so that a frozen backbone says where things are.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data (recorded with
# observation.pixels.primary by `tools/make_pretrain_data.py`). Paths are relative to this file.
base: ../uniact-mini.yaml
out: ../../../runs/pretrain/uniact-mini-object-positions
object_loss_weight: 1.0
