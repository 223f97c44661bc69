<?xml version="1.0"?>
<!--
  UR5 (CB3) kinematics, written from Universal Robots' published standard Denavit-Hartenberg
  parameters ("DH parameters for calculations of kinematics and dynamics", UR support article):

    joint   d (m)      a (m)      alpha (rad)
    1       0.089159   0          pi/2
    2       0         -0.425      0
    3       0         -0.39225    0
    4       0.10915    0          pi/2
    5       0.09465    0         -pi/2
    6       0.0823     0          0

  Standard DH: base_from_link_i = base_from_link_{i-1} * Rz(q_i) * Tz(d_i) * Tx(a_i) * Rx(alpha_i).
  URDF applies `origin` before the joint rotation, so the constant part of link i-1
  (Tz(d) Tx(a) Rx(alpha), i.e. xyz = (a, 0, d), rpy = (alpha, 0, 0)) is the origin of joint i,
  and the last one is the fixed joint to the flange. "base" is the UR controller's base frame
  (the frame of actual_TCP_pose), "flange" is tool0 with a zero TCP offset.

  Limits: +-2 pi on every joint, pi rad/s (UR5 datasheet joint speed 180 deg/s); efforts are the
  datasheet's 150 N m (base, shoulder, elbow) and 28 N m (wrists). No inertial or visual data:
  the simulator drives the flange kinematically.
-->
<robot name="ur5">
  <link name="base"/>
  <link name="shoulder_link"/>
  <link name="upper_arm_link"/>
  <link name="forearm_link"/>
  <link name="wrist_1_link"/>
  <link name="wrist_2_link"/>
  <link name="wrist_3_link"/>
  <link name="flange"/>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089159" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.10915" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
</robot>
