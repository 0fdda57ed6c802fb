<?xml version="1.0"?>
<!--
  SO-101 arm (TheRobotStudio / Hugging Face LeRobot), kinematics only (no meshes, no inertia),
  for the URDF loader: the HIPS chain runs from link "base" to link "gripperframe" (the tool
  point between the jaws) through the five arm joints shoulder_pan, shoulder_lift, elbow_flex,
  wrist_flex and wrist_roll. The jaw (joint "gripper", servo 6) hangs off link "gripper" and is
  not on that path: the gripper is a separate servo, never part of the chain.

  Joint origins, axes and limits are those of Simulation/SO101/so101_new_calib.urdf in
  TheRobotStudio/SO-ARM100, as collected in shared/spec/so101-feetech.md: every joint turns
  about its local z axis, origins in metres, rpy in radians (child relative to parent). Joint
  zero is the LeRobot mid-range pose (every servo at 2048 counts after LeRobot's homing offset).
  URDF is z-up; the base frame is the one of that file.
-->
<robot name="so101">
  <link name="base"/>
  <link name="shoulder"/>
  <link name="upper_arm"/>
  <link name="lower_arm"/>
  <link name="wrist"/>
  <link name="gripper"/>
  <link name="gripperframe"/>
  <link name="moving_jaw"/>
  <link name="baseframe"/>

  <joint name="shoulder_pan" type="revolute">
    <parent link="base"/>
    <child link="shoulder"/>
    <origin xyz="0.0207909 -0.0230745 0.0948817" rpy="-3.14159 6.03684e-16 1.5708"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.91986" upper="1.91986" effort="10" velocity="10"/>
  </joint>

  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder"/>
    <child link="upper_arm"/>
    <origin xyz="-0.0303992 -0.0182778 -0.0542" rpy="-1.5708 -1.5708 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.74533" upper="1.74533" effort="10" velocity="10"/>
  </joint>

  <joint name="elbow_flex" type="revolute">
    <parent link="upper_arm"/>
    <child link="lower_arm"/>
    <origin xyz="-0.11257 -0.028 2.46e-16" rpy="-1.23e-15 5.76e-16 1.5708"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.69" upper="1.69" effort="10" velocity="10"/>
  </joint>

  <joint name="wrist_flex" type="revolute">
    <parent link="lower_arm"/>
    <child link="wrist"/>
    <origin xyz="-0.1349 0.0052 1.65e-16" rpy="3.25e-15 2.86e-15 -1.5708"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.65806" upper="1.65806" effort="10" velocity="10"/>
  </joint>

  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/>
    <child link="gripper"/>
    <origin xyz="0 -0.0611 0.0181" rpy="1.5708 -9.38e-08 3.14159"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.74385" upper="2.84121" effort="10" velocity="10"/>
  </joint>

  <joint name="gripperframe_joint" type="fixed">
    <parent link="gripper"/>
    <child link="gripperframe"/>
    <origin xyz="-0.0079 -0.000218121 -0.0981274" rpy="1.5708 1.2e-16 1.5708"/>
  </joint>

  <joint name="gripper" type="revolute">
    <parent link="gripper"/>
    <child link="moving_jaw"/>
    <origin xyz="0.0202 0.0188 -0.0234" rpy="1.5708 -5.1e-17 -1.4e-14"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.174533" upper="1.74533" effort="10" velocity="10"/>
  </joint>

  <joint name="baseframe_joint" type="fixed">
    <parent link="base"/>
    <child link="baseframe"/>
    <origin xyz="0.020791 0.0157608 0.0324817" rpy="0 0 0"/>
  </joint>
</robot>
