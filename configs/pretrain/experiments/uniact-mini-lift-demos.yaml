# An experiment (docs/uniact-mini-experiments.md): the shipped recipe (2026-12-21) with its 600 extra
# `lift` episodes for panda abs_joint, the language test's domain, recorded with 1 cm of camera
# jitter (what `collect --randomize` gives a new robot's demos, and what the new head of
# benchmarks/language_head.py trained on) in place of the data tool's 3 cm; the same seeds, so
# one thing changes. The other datasets are the shipped ones.
# Data: `.venv/bin/python tools/make_pretrain_data.py --recipe THIS` (only lift_demos is new)
# Run: `uniact-adapt pretrain --config THIS`. Paths are relative to this file.
base: ../uniact-mini.yaml
out: ../../../runs/pretrain/uniact-mini-lift-demos
domains:
  - name: panda_rel_eef
    arm: panda
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/panda_rel_eef/lift, ../../../runs/pretrain-data/panda_rel_eef/pick_place, ../../../runs/pretrain-data/panda_rel_eef/push, ../../../runs/pretrain-data/panda_rel_eef/stack_colors]
  - name: panda_abs_joint
    arm: panda
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/panda_abs_joint/lift, ../../../runs/pretrain-data/panda_abs_joint/pick_place, ../../../runs/pretrain-data/panda_abs_joint/push, ../../../runs/pretrain-data/panda_abs_joint/stack_colors, ../../../runs/pretrain-data/panda_abs_joint/lift_demos]
    # The shipped recipe's 600 more `lift` episodes (seeds 80000-80599), with the camera jitter of a
    # new robot's demos (`collect --randomize`: 1 cm) in place of the data tool's 3 cm
    fixed_datasets: {lift_demos: {task: lift, episodes: 600, seed: 80000, camera_jitter: 0.01}}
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
