# The recipe shipped on 2026-12-21 before uniact-mini-lift-demos.yaml replaced it the same day
# (docs/pretraining.md), and the run that made those weights (research/uniact-mini-experiments.md,
# Head refinement): the recipe shipped on 2026-12-20 (uniact-mini-shipped-2026-12-20.yaml) with
# a second fixed `lift` dataset for panda abs_joint (`lift_extra`, so 600 episodes at seeds
# 80000-80599 with `lift_more`, at the data tool's 3 cm of camera jitter) and the head refinement
# (`head_refinement`, pretraining/refinement.py): hard u* and plain views, what a policy feeds a
# head. Measured 2026-12-21 (seed 0): data 79.6 min, training 47.2 min, refinement 10 min; 215
# codes, perplexity 118.1; language test 67/100 (56% of the first 50 with the heads before
# refinement); frozen AIRBOT transfer (pretrained/100) 56%.
# Data: `.venv/bin/python tools/make_pretrain_data.py --recipe THIS`
# Run: `uniact-adapt pretrain --config THIS`. Paths are relative to this file.
base: uniact-mini-shipped-2026-12-20.yaml
out: ../../../runs/pretrain/uniact-mini-refined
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
head_refinement: {}
