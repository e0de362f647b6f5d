# An experiment, not shipped (research/uniact-mini-experiments.md, Goal warm-up): the shipped recipe with the vision
# backbone pretrained on each arm's wrist camera too. The heads a new robot gets read its primary
# and wrist views (`new-robot`'s closed-loop recipe), but the backbone never saw a wrist view in
# pretraining; on AIRBOT the failed episodes are failed grasps, which only the wrist view shows
# closely. The pretraining heads read the mean of both views' tokens, as a new robot's head does;
# the extractor and the object and goal terms read the primary camera alone.
# Measured 2026-12-20 (seed 0): 198 codes, perplexity 112.0, 108 min of training; frozen transfer
# pretrained/100 56%, backbone_only/100 68% (50% and 44% shipped): the backbone gains, u* adds
# nothing on top; language test 8/50 (16/50 shipped); over the 3 h budget with its data: not shipped.
# Data: the shipped recipe's episodes (same seeds), recorded with both cameras:
#   .venv/bin/python tools/make_pretrain_data.py --recipe THIS --like runs/pretrain-data
# Run: `uniact-adapt pretrain --config THIS`. Paths are relative to this file.
base: uniact-mini-shipped-2026-12-20.yaml
out: ../../../runs/pretrain/uniact-mini-wrist-views
extra_camera_keys: [observation.images.wrist]
domains:
  - name: panda_rel_eef
    arm: panda
    interface: rel_eef
    datasets: [../../../runs/pretrain-data-wrist/panda_rel_eef/lift, ../../../runs/pretrain-data-wrist/panda_rel_eef/pick_place, ../../../runs/pretrain-data-wrist/panda_rel_eef/push, ../../../runs/pretrain-data-wrist/panda_rel_eef/stack_colors]
  - name: panda_abs_joint
    arm: panda
    interface: abs_joint
    datasets: [../../../runs/pretrain-data-wrist/panda_abs_joint/lift, ../../../runs/pretrain-data-wrist/panda_abs_joint/pick_place, ../../../runs/pretrain-data-wrist/panda_abs_joint/push, ../../../runs/pretrain-data-wrist/panda_abs_joint/stack_colors, ../../../runs/pretrain-data-wrist/panda_abs_joint/lift_more]
    fixed_datasets: {lift_more: {task: lift, episodes: 300, seed: 80000}}
    weight: 4.0
  - name: kuka_iiwa_abs_eef
    arm: kuka_iiwa
    interface: abs_eef
    datasets: [../../../runs/pretrain-data-wrist/kuka_iiwa_abs_eef/lift, ../../../runs/pretrain-data-wrist/kuka_iiwa_abs_eef/pick_place, ../../../runs/pretrain-data-wrist/kuka_iiwa_abs_eef/push, ../../../runs/pretrain-data-wrist/kuka_iiwa_abs_eef/stack_colors]
  - name: kuka_iiwa_rel_joint
    arm: kuka_iiwa
    interface: rel_joint
    datasets: [../../../runs/pretrain-data-wrist/kuka_iiwa_rel_joint/lift, ../../../runs/pretrain-data-wrist/kuka_iiwa_rel_joint/pick_place, ../../../runs/pretrain-data-wrist/kuka_iiwa_rel_joint/push, ../../../runs/pretrain-data-wrist/kuka_iiwa_rel_joint/stack_colors]
  - name: xarm6_rel_eef
    arm: xarm6
    interface: rel_eef
    datasets: [../../../runs/pretrain-data-wrist/xarm6_rel_eef/lift, ../../../runs/pretrain-data-wrist/xarm6_rel_eef/pick_place, ../../../runs/pretrain-data-wrist/xarm6_rel_eef/push, ../../../runs/pretrain-data-wrist/xarm6_rel_eef/stack_colors]
  - name: xarm6_abs_eef
    arm: xarm6
    interface: abs_eef
    datasets: [../../../runs/pretrain-data-wrist/xarm6_abs_eef/lift, ../../../runs/pretrain-data-wrist/xarm6_abs_eef/pick_place, ../../../runs/pretrain-data-wrist/xarm6_abs_eef/push, ../../../runs/pretrain-data-wrist/xarm6_abs_eef/stack_colors]
  - name: ur5_rel_joint
    arm: ur5
    interface: rel_joint
    datasets: [../../../runs/pretrain-data-wrist/ur5_rel_joint/lift, ../../../runs/pretrain-data-wrist/ur5_rel_joint/pick_place, ../../../runs/pretrain-data-wrist/ur5_rel_joint/push, ../../../runs/pretrain-data-wrist/ur5_rel_joint/stack_colors]
  - name: ur5_abs_eef
    arm: ur5
    interface: abs_eef
    datasets: [../../../runs/pretrain-data-wrist/ur5_abs_eef/lift, ../../../runs/pretrain-data-wrist/ur5_abs_eef/pick_place, ../../../runs/pretrain-data-wrist/ur5_abs_eef/push, ../../../runs/pretrain-data-wrist/ur5_abs_eef/stack_colors]
  - name: z1_abs_joint
    arm: z1
    interface: abs_joint
    datasets: [../../../runs/pretrain-data-wrist/z1_abs_joint/lift, ../../../runs/pretrain-data-wrist/z1_abs_joint/pick_place, ../../../runs/pretrain-data-wrist/z1_abs_joint/push, ../../../runs/pretrain-data-wrist/z1_abs_joint/stack_colors]
  - name: z1_rel_eef
    arm: z1
    interface: rel_eef
    datasets: [../../../runs/pretrain-data-wrist/z1_rel_eef/lift, ../../../runs/pretrain-data-wrist/z1_rel_eef/pick_place, ../../../runs/pretrain-data-wrist/z1_rel_eef/push, ../../../runs/pretrain-data-wrist/z1_rel_eef/stack_colors]
