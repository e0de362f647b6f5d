# The recipe shipped from 2026-12-18 to 2026-12-20 (docs/pretraining.md), kept as the base of the
# experiments that started from it; today's ../uniact-mini.yaml grew out of it (goal warm-up,
# counterfactual instructions, closed-loop heads, more `lift` data).
#
# Data: 5 arms (AIRBOT held out, as in the paper) x 2 control interfaces each = 10 domains, every
# interface on 2-3 arms; each domain holds one dataset per task (about 5K frames each, 200K in all).
# Measured 2026-12-18 (shipped until 2026-12-20): 141 codes on held-out frames (perplexity 76.1);
# frozen AIRBOT transfer (pretrained/100) 56%; the language test 0/50.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
out: ../../../runs/pretrain/uniact-mini-shipped-2026-12-18
frame_dir: ../../../runs/pretrain-frames
domains:
  - name: panda_rel_eef
    arm: panda
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/panda_rel_eef/lift, ../../../runs/pretrain-data/panda_rel_eef/pick_place, ../../../runs/pretrain-data/panda_rel_eef/push, ../../../runs/pretrain-data/panda_rel_eef/stack_colors]
  - name: panda_abs_joint
    arm: panda
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/panda_abs_joint/lift, ../../../runs/pretrain-data/panda_abs_joint/pick_place, ../../../runs/pretrain-data/panda_abs_joint/push, ../../../runs/pretrain-data/panda_abs_joint/stack_colors]
  - name: kuka_iiwa_abs_eef
    arm: kuka_iiwa
    interface: abs_eef
    datasets: [../../../runs/pretrain-data/kuka_iiwa_abs_eef/lift, ../../../runs/pretrain-data/kuka_iiwa_abs_eef/pick_place, ../../../runs/pretrain-data/kuka_iiwa_abs_eef/push, ../../../runs/pretrain-data/kuka_iiwa_abs_eef/stack_colors]
  - name: kuka_iiwa_rel_joint
    arm: kuka_iiwa
    interface: rel_joint
    datasets: [../../../runs/pretrain-data/kuka_iiwa_rel_joint/lift, ../../../runs/pretrain-data/kuka_iiwa_rel_joint/pick_place, ../../../runs/pretrain-data/kuka_iiwa_rel_joint/push, ../../../runs/pretrain-data/kuka_iiwa_rel_joint/stack_colors]
  - name: xarm6_rel_eef
    arm: xarm6
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/xarm6_rel_eef/lift, ../../../runs/pretrain-data/xarm6_rel_eef/pick_place, ../../../runs/pretrain-data/xarm6_rel_eef/push, ../../../runs/pretrain-data/xarm6_rel_eef/stack_colors]
  - name: xarm6_abs_eef
    arm: xarm6
    interface: abs_eef
    datasets: [../../../runs/pretrain-data/xarm6_abs_eef/lift, ../../../runs/pretrain-data/xarm6_abs_eef/pick_place, ../../../runs/pretrain-data/xarm6_abs_eef/push, ../../../runs/pretrain-data/xarm6_abs_eef/stack_colors]
  - name: ur5_rel_joint
    arm: ur5
    interface: rel_joint
    datasets: [../../../runs/pretrain-data/ur5_rel_joint/lift, ../../../runs/pretrain-data/ur5_rel_joint/pick_place, ../../../runs/pretrain-data/ur5_rel_joint/push, ../../../runs/pretrain-data/ur5_rel_joint/stack_colors]
  - name: ur5_abs_eef
    arm: ur5
    interface: abs_eef
    datasets: [../../../runs/pretrain-data/ur5_abs_eef/lift, ../../../runs/pretrain-data/ur5_abs_eef/pick_place, ../../../runs/pretrain-data/ur5_abs_eef/push, ../../../runs/pretrain-data/ur5_abs_eef/stack_colors]
  - name: z1_abs_joint
    arm: z1
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/z1_abs_joint/lift, ../../../runs/pretrain-data/z1_abs_joint/pick_place, ../../../runs/pretrain-data/z1_abs_joint/push, ../../../runs/pretrain-data/z1_abs_joint/stack_colors]
  - name: z1_rel_eef
    arm: z1
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/z1_rel_eef/lift, ../../../runs/pretrain-data/z1_rel_eef/pick_place, ../../../runs/pretrain-data/z1_rel_eef/push, ../../../runs/pretrain-data/z1_rel_eef/stack_colors]
# The architecture is MiniConfig's default (extractors/mini.py): 96x96 input, 2.0M parameters.
# 11000 steps x 64 = 3.6 epochs of 205K frames, about 45 min on an idle 2-core machine (58 min for the shipped run, part of it shared)
# (benchmarks/results/pretrain_speed.json: ~240 ms per step).
model: {}
steps: 11000
batch_size: 64
lr: 0.0005
temperature_start: 2.0
temperature_end: 0.5
held_out_fraction: 0.05
checkpoint_every: 500
validate_every: 1000
seed: 0
# The object-position term (docs/pretraining.md): a small MLP on the backbone's pooled token learns
# where the arm's TCP and the task's objects are in the image, so that a frozen backbone says where
# things are; it is a training aid and is not shipped. With it, the codebook usage term needs 0.05
# (0.02 before the term) to keep the held-out codebook use above 64 codes (61 at 0.02).
object_loss_weight: 1.0
codebook_usage_weight: 0.05
# The goal-position term (docs/pretraining.md): a small MLP on u* learns where the instruction's
# object is in the image, so that u*, the one input of a head that depends on the instruction,
# says which object it names; a training aid, not shipped. With it the held-out codebook use rose
# from 76 codes (perplexity 43.5) to 141 (76.1).
goal_loss_weight: 1.0
