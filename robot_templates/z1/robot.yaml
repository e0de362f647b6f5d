# Unitree Z1 (6-DoF) from example-robot-data. Its URDF has no TCP link, so the gripper's
# stator link is the TCP frame (x = approach direction); the gripper is one revolute jaw.
name: z1
urdf: example-robot-data://z1_description/urdf/z1.urdf
base_pose: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
control_rate_hz: 20.0
arms:
  - name: arm
    base_frame: link00
    tcp_frame: gripperStator
    joints: [joint1, joint2, joint3, joint4, joint5, joint6]
    lower: [-2.617993878, 0.0, -2.879793266, -1.518436449, -1.343903524, -2.792526803]
    upper: [2.617993878, 2.967059728, 0.0, 1.518436449, 1.343903524, 2.792526803]
    max_speed: [3.1415, 3.1415, 3.1415, 3.1415, 3.1415, 3.1415]
    home: [0.0, 1.2, -1.2, 0.0, 0.0, 0.0]
    gripper:
      joints: [jointGripper]
      open: [-1.5707]
      closed: [0.0]
cameras:
  - name: primary
    frame: world
    position: [1.0, 0.4, 0.6]
    look_at: [0.35, 0.0, 0.1]
    up: [0.0, 0.0, 1.0]
    width: 128
    height: 128
    intrinsics: {fx: 110.851252, fy: 110.851252, cx: 64.0, cy: 64.0}
interface: abs_joint
