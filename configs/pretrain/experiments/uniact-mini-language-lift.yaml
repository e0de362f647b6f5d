# An experiment, not shipped (README, uniact-mini, Goal warm-up): the closed-loop-heads recipe
# (uniact-mini-goal-warmup-proprio-heads.yaml) with far more of the language test's task for the
# head that runs it. There the panda_abs_joint head saw about 10K `lift` samples in pretraining
# (36 episodes, one domain of ten) and lifted no cube, where a head trained on 200 `lift` demos
# on the same kind of extractor lifted the named one in 22/50. Here that domain also holds
# `lift_more`, 300 more `lift` episodes (25,446 frames; seeds from 80000, below every other
# dataset's and the eval seeds, with tools/make_pretrain_data.py's scene randomization), and is
# drawn at weight 4 of 13: about 136K `lift` samples. lift_more was collected (13.1 min) by
#   python -c "import sys; sys.path.insert(0, 'tools'); from pathlib import Path; from make_pretrain_data import SCENE, CAMERA; from uniact_adapt.sim.collect import CollectConfig, collect; from uniact_adapt.workspace import load_workspace; collect(load_workspace(Path('runs/pretrain-data/workspaces/panda_abs_joint')), Path('runs/pretrain-data/panda_abs_joint/lift_more'), CollectConfig(episodes=300, task='lift', variant='easy', seed=80000, cameras=[CAMERA], scene=SCENE, workers=2), resume=True)"
# Measured 2026-12-19 (87.7 min at two threads): 196 codes, perplexity 108.2; goal MLP nearer the
# named object on 85% of held-out first frames; the language test 16/50 (goes for the named cube
# in 45/50); frozen AIRBOT transfer (pretrained/100) 50%.
# Run: `uniact-adapt pretrain --config THIS` on the shipped recipe's data plus lift_more. Paths are relative to this file.
base: uniact-mini-goal-warmup-proprio-heads.yaml
out: ../../../runs/pretrain/uniact-mini-language-lift
domains:
  - name: panda_rel_eef
    arm: panda
    interface: rel_eef
    datasets: [../../../runs/pretrain-data/panda_rel_eef/lift, ../../../runs/pretrain-data/panda_rel_eef/pick_place, ../../../runs/pretrain-data/panda_rel_eef/push, ../../../runs/pretrain-data/panda_rel_eef/stack_colors]
  - name: panda_abs_joint
    arm: panda
    interface: abs_joint
    datasets: [../../../runs/pretrain-data/panda_abs_joint/lift, ../../../runs/pretrain-data/panda_abs_joint/pick_place, ../../../runs/pretrain-data/panda_abs_joint/push, ../../../runs/pretrain-data/panda_abs_joint/stack_colors, ../../../runs/pretrain-data/panda_abs_joint/lift_more]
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
