# Franka Emika Panda (7-DoF) from the URDF that ships with pybullet_data.
# A URDF from a package is referenced as <package>://<path inside its data folder>.
name: panda
urdf: pybullet_data://franka_panda/panda.urdf
base_pose: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
control_rate_hz: 20.0
arms:
  - name: arm
    base_frame: panda_link0
    # panda_grasptarget: between the fingertips (1.1 cm above their tips), z = approach direction,
    # y = finger opening axis (the Panda's own frame; other templates put the fingers along x).
    tcp_frame: panda_grasptarget
    joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
    lower: [-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671]
    upper: [2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671]
    max_speed: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
    # Gripper pointing down over the table, TCP at (0.5, 0, 0.2) (the "ready" posture's TCP is
    # at 0.49 m, far above the tabletop tasks' objects).
    home: [0.0, 0.042786, 0.0, -2.375259, 0.0, 2.418043, 0.785403]
    gripper:
      joints: [panda_finger_joint1, panda_finger_joint2]
      open: [0.04, 0.04]
      closed: [0.0, 0.0]
cameras:
  - name: primary
    frame: world
    # In front of and beside the object region (ARM_REGIONS in uniact_adapt/sim/tasks/tabletop.py), looking at it.
    position: [1.0, 0.3, 0.5]
    look_at: [0.42, 0.0, 0.03]
    up: [0.0, 0.0, 1.0]
    width: 128
    height: 128
    intrinsics: {fx: 110.851252, fy: 110.851252, cx: 64.0, cy: 64.0}
  - name: wrist
    frame: panda_grasptarget
    position: [0.0, 0.06, -0.12]
    look_at: [0.0, 0.0, 0.08]
    up: [0.0, 1.0, 0.0]
    width: 128
    height: 128
    intrinsics: {fx: 64.0, fy: 64.0, cx: 64.0, cy: 64.0}
interface: abs_joint
