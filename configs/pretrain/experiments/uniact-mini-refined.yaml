# The recipe shipped on 2026-12-21 before uniact-mini-lift-demos.yaml replaced it the same day
# (README, uniact-mini), and the run that made those weights (docs/uniact-mini-experiments.md,
# Head refinement): the recipe shipped on 2026-12-20 (uniact-mini-shipped-2026-12-20.yaml) with
# a second fixed `lift` dataset for panda abs_joint (`lift_extra`, so 600 episodes at seeds
# 80000-80599 with `lift_more`, at the data tool's 3 cm of camera jitter) and the head refinement
# (`head_refinement`, pretraining/refinement.py): hard u* and plain views, what a policy feeds a
# head. Measured 2026-12-21 (seed 0): data 79.6 min, training 47.2 min, refinement 10 min; 215
# codes, perplexity 118.1; language test 67/100 (56% of the first 50 with the heads before
# refinement); frozen AIRBOT transfer (pretrained/100) 56%.
# Data: `.venv/bin/python tools/make_pretrain_data.py --recipe THIS`
# Run: `uniact-adapt pretrain --config THIS`. Paths are relative to this file.
out: ../../../runs/pretrain/uniact-mini-refined
frame_dir: ../../../runs/pretrain-frames
domains:
  - name: panda_rel_eef
    arm: panda
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/panda_rel_eef/lift, ../../../runs/pretrain-data/panda_rel_eef/pick_place, ../../../runs/pretrain-data/panda_rel_eef/push, ../../../runs/pretrain-data/panda_rel_eef/stack_colors]
  - name: panda_abs_joint
    arm: panda
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/panda_abs_joint/lift, ../../../runs/pretrain-data/panda_abs_joint/pick_place, ../../../runs/pretrain-data/panda_abs_joint/push, ../../../runs/pretrain-data/panda_abs_joint/stack_colors, ../../../runs/pretrain-data/panda_abs_joint/lift_more, ../../../runs/pretrain-data/panda_abs_joint/lift_extra]
    # 600 more `lift` episodes for the head the language test runs (the Language section below)
    fixed_datasets: {lift_more: {task: lift, episodes: 300, seed: 80000}, lift_extra: {task: lift, episodes: 300, seed: 80300}}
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
# The object-position term (README, uniact-mini): a small MLP on the backbone's pooled token learns
# where the arm's TCP and the task's objects are in the image, so that a frozen backbone says where
# things are; it is a training aid and is not shipped. With it, the codebook usage term needs 0.05
# (0.02 before the term) to keep the held-out codebook use above 64 codes (61 at 0.02).
object_loss_weight: 1.0
codebook_usage_weight: 0.05
# The goal-position term (README, uniact-mini): a small MLP on u* learns where the instruction's
# object is in the image, so that u*, the one input of a head that depends on the instruction,
# says which object it names; a training aid, not shipped. Half its frames name another object
# than the episode's (counterfactual instructions), so that only the colour word tells the goal;
# the first 6000 steps train it alone on the first 8 frames of every episode (the goal warm-up,
# as benchmarks/grounding_probe.py found it must start), then everything trains together.
goal_loss_weight: 1.0
goal_counterfactual_share: 0.5
goal_warmup_steps: 6000
# The head refinement (pretraining/refinement.py; README, uniact-mini): after training, every head
# trains 5000 more steps on frozen features of its frames, hard u* and plain views, what a policy
# feeds it. The language test's head: 56% before, 68% after (experiments/uniact-mini-refined.yaml).
head_refinement: {}
