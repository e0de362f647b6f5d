# The recipe shipped from 2026-12-20 to 2026-12-21 (docs/pretraining.md), kept as the base of the
# experiments that started from it; today's ../uniact-mini.yaml adds 300 more `lift` episodes for
# panda_abs_joint and the head refinement (experiments/uniact-mini-refined.yaml).
#
# Data: 5 arms (AIRBOT held out, as in the paper) x 2 control interfaces each = 10 domains, every
# interface on 2-3 arms; each domain holds one dataset per task (about 5K frames each, 200K in all),
# and panda_abs_joint 300 `lift` episodes more.
# Measured 2026-12-20 (shipped until 2026-12-21): 196 codes on held-out frames (perplexity 108.2);
# frozen AIRBOT transfer (pretrained/100) 50%; the language test 16/50.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data. Paths are relative to this file.
out: ../../../runs/pretrain/uniact-mini-shipped-2026-12-20
frame_dir: ../../../runs/pretrain-frames
domains:
  - name: panda_rel_eef
    arm: panda
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/panda_rel_eef/lift, ../../../runs/pretrain-data/panda_rel_eef/pick_place, ../../../runs/pretrain-data/panda_rel_eef/push, ../../../runs/pretrain-data/panda_rel_eef/stack_colors]
  - name: panda_abs_joint
    arm: panda
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/panda_abs_joint/lift, ../../../runs/pretrain-data/panda_abs_joint/pick_place, ../../../runs/pretrain-data/panda_abs_joint/push, ../../../runs/pretrain-data/panda_abs_joint/stack_colors, ../../../runs/pretrain-data/panda_abs_joint/lift_more]
    # 300 more `lift` episodes for the head the language test runs (the Language section below)
    fixed_datasets: {lift_more: {task: lift, episodes: 300, seed: 80000}}
    weight: 4.0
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
model: {}
# 6000 goal warm-up steps (below), then 11000 x 64: 3.2 epochs of the training frames.
steps: 11000
batch_size: 64
lr: 0.0005
temperature_start: 2.0
temperature_end: 0.5
held_out_fraction: 0.05
checkpoint_every: 500
validate_every: 1000
seed: 0
# Crops that keep 80-100% of the image: the camera is fixed and the targets are absolute.
crop_area: [0.8, 1.0]
# Closed-loop pretraining heads, like the ones `new-robot` gives a new robot (the language test
# runs one in closed loop): 512-512, the arm's proprio in (with noise), 16-step chunks, ensembled.
head: {hidden_sizes: [512, 512]}
chunk_length: 16
use_proprio: true
proprio_noise: 0.05
execution: ensemble
# The object-position term (docs/pretraining.md): a small MLP on the backbone's pooled token learns
# where the arm's TCP and the task's objects are in the image, so that a frozen backbone says where
# things are; it is a training aid and is not shipped. With it, the codebook usage term needs 0.05
# (0.02 before the term) to keep the held-out codebook use above 64 codes (61 at 0.02).
object_loss_weight: 1.0
codebook_usage_weight: 0.05
# The goal-position term (docs/pretraining.md): a small MLP on u* learns where the instruction's
# object is in the image, so that u*, the one input of a head that depends on the instruction,
# says which object it names; a training aid, not shipped. Half its frames name another object
# than the episode's (counterfactual instructions), so that only the colour word tells the goal;
# the first 6000 steps train it alone on the first 8 frames of every episode (the goal warm-up,
# as benchmarks/grounding_probe.py found it must start), then everything trains together.
goal_loss_weight: 1.0
goal_counterfactual_share: 0.5
goal_warmup_steps: 6000
