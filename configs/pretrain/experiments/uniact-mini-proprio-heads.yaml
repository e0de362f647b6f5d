# An experiment, not shipped (README, uniact-mini): the shipped recipe (../uniact-mini.yaml) with
# closed-loop pretraining heads (512-512, proprio with noise 0.05, 16-step chunks, ensembled) and
# crops of 80-100%. Measured on 2026-12-17: 62 codes on held-out frames (perplexity 38.1); a frozen
# head on AIRBOT stack_cube 34% with 100 demos and 16% with 20 (benchmarks/results/
# transfer_proprio_heads.json), against the shipped model's 22% and 4%.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data.
# Paths are relative to this file.
out: ../../../runs/pretrain/uniact-mini-proprio-heads
frame_dir: ../../../runs/pretrain-frames
domains:
  - name: panda_rel_eef
    arm: panda
    chunk_length: 16
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/panda_rel_eef/lift, ../../../runs/pretrain-data/panda_rel_eef/pick_place, ../../../runs/pretrain-data/panda_rel_eef/push, ../../../runs/pretrain-data/panda_rel_eef/stack_colors]
  - name: panda_abs_joint
    arm: panda
    chunk_length: 16
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/panda_abs_joint/lift, ../../../runs/pretrain-data/panda_abs_joint/pick_place, ../../../runs/pretrain-data/panda_abs_joint/push, ../../../runs/pretrain-data/panda_abs_joint/stack_colors]
  - name: kuka_iiwa_abs_eef
    arm: kuka_iiwa
    chunk_length: 16
    interface: abs_eef
    datasets: [../../../runs/pretrain-data/kuka_iiwa_abs_eef/lift, ../../../runs/pretrain-data/kuka_iiwa_abs_eef/pick_place, ../../../runs/pretrain-data/kuka_iiwa_abs_eef/push, ../../../runs/pretrain-data/kuka_iiwa_abs_eef/stack_colors]
  - name: kuka_iiwa_rel_joint
    arm: kuka_iiwa
    chunk_length: 16
    interface: rel_joint
    datasets: [../../../runs/pretrain-data/kuka_iiwa_rel_joint/lift, ../../../runs/pretrain-data/kuka_iiwa_rel_joint/pick_place, ../../../runs/pretrain-data/kuka_iiwa_rel_joint/push, ../../../runs/pretrain-data/kuka_iiwa_rel_joint/stack_colors]
  - name: xarm6_rel_eef
    arm: xarm6
    chunk_length: 16
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/xarm6_rel_eef/lift, ../../../runs/pretrain-data/xarm6_rel_eef/pick_place, ../../../runs/pretrain-data/xarm6_rel_eef/push, ../../../runs/pretrain-data/xarm6_rel_eef/stack_colors]
  - name: xarm6_abs_eef
    arm: xarm6
    chunk_length: 16
    interface: abs_eef
    datasets: [../../../runs/pretrain-data/xarm6_abs_eef/lift, ../../../runs/pretrain-data/xarm6_abs_eef/pick_place, ../../../runs/pretrain-data/xarm6_abs_eef/push, ../../../runs/pretrain-data/xarm6_abs_eef/stack_colors]
  - name: ur5_rel_joint
    arm: ur5
    chunk_length: 16
    interface: rel_joint
    datasets: [../../../runs/pretrain-data/ur5_rel_joint/lift, ../../../runs/pretrain-data/ur5_rel_joint/pick_place, ../../../runs/pretrain-data/ur5_rel_joint/push, ../../../runs/pretrain-data/ur5_rel_joint/stack_colors]
  - name: ur5_abs_eef
    arm: ur5
    chunk_length: 16
    interface: abs_eef
    datasets: [../../../runs/pretrain-data/ur5_abs_eef/lift, ../../../runs/pretrain-data/ur5_abs_eef/pick_place, ../../../runs/pretrain-data/ur5_abs_eef/push, ../../../runs/pretrain-data/ur5_abs_eef/stack_colors]
  - name: z1_abs_joint
    arm: z1
    chunk_length: 16
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/z1_abs_joint/lift, ../../../runs/pretrain-data/z1_abs_joint/pick_place, ../../../runs/pretrain-data/z1_abs_joint/push, ../../../runs/pretrain-data/z1_abs_joint/stack_colors]
  - name: z1_rel_eef
    arm: z1
    chunk_length: 16
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/z1_rel_eef/lift, ../../../runs/pretrain-data/z1_rel_eef/pick_place, ../../../runs/pretrain-data/z1_rel_eef/push, ../../../runs/pretrain-data/z1_rel_eef/stack_colors]
# The architecture is MiniConfig's default (extractors/mini.py): 96x96 input, 2.0M parameters.
# 11000 steps x 64 = 3.4 epochs of 207K frames, about 45 min on an idle 2-core machine
# (benchmarks/results/pretrain_speed.json: ~240 ms per step).
model: {}
# Heads built like the closed-loop MLP recipe that new robots get (`new-robot`: 512-512, proprio with
# noise 0.05, 16-step chunks, ensembled): with the arm's pose an input, the backbone's loss is
# earned by showing where the objects are, which is what carries over to an arm it never saw.
head: {hidden_sizes: [512, 512]}
use_proprio: true
proprio_noise: 0.05
execution: ensemble
# Crops that keep 80-100% of the image (official: 50-100%), as `train --train-vision-backbone`
# uses on AIRBOT: the targets are absolute, so large crops move the objects while the action stays.
crop_area: [0.8, 1.0]
steps: 11000
batch_size: 64
lr: 0.0005
temperature_start: 2.0
temperature_end: 0.5
held_out_fraction: 0.05
checkpoint_every: 500
validate_every: 1000
seed: 0
