<?xml version="1.0"?>
<!--
  ROBOTIS OpenManipulator-X, kinematics only (no meshes, no inertia): the same chain as
  presets/openmanipulator-x.toml, for the URDF loader (base link "world", tip link
  "end_effector_link").

  Dimensions, axes and joint limits follow ROBOTIS open_manipulator_libs
  (OpenManipulator::initOpenManipulator); ROBOTIS' open_manipulator_description URDF has the
  same link offsets but puts joint1 at z = 0 (its world frame is 17 mm higher, at the
  joint1 mounting) and uses tighter ROS 2 limits. The gripper fingers are prismatic joints
  (ROBOTIS: 0.0817 m past joint4, +-0.021 m to the sides); loading a chain that ends on a
  finger link fails with an error naming the joint.
-->
<robot name="openmanipulator-x">
  <link name="world"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="link4"/>
  <link name="link5"/>
  <link name="end_effector_link"/>
  <link name="gripper_left_link"/>
  <link name="gripper_right_link"/>

  <joint name="world_fixed" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="world"/>
    <child link="link1"/>
  </joint>

  <joint name="joint1" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.012 0.0 0.017" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="1" velocity="4.8"/>
  </joint>

  <joint name="joint2" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.0 0.0 0.0595" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.05" upper="1.5707963267948966" effort="1" velocity="4.8"/>
  </joint>

  <joint name="joint3" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.024 0 0.128" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267948966" upper="1.53" effort="1" velocity="4.8"/>
  </joint>

  <joint name="joint4" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.124 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="2.0" effort="1" velocity="4.8"/>
  </joint>

  <joint name="end_effector_joint" type="fixed">
    <parent link="link5"/>
    <child link="end_effector_link"/>
    <origin xyz="0.126 0.0 0.0" rpy="0 0 0"/>
  </joint>

  <joint name="gripper_left_joint" type="prismatic">
    <parent link="link5"/>
    <child link="gripper_left_link"/>
    <origin xyz="0.0817 0.021 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.010" upper="0.019" effort="1" velocity="4.8"/>
  </joint>

  <joint name="gripper_right_joint" type="prismatic">
    <parent link="link5"/>
    <child link="gripper_right_link"/>
    <origin xyz="0.0817 -0.021 0.0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.010" upper="0.019" effort="1" velocity="4.8"/>
    <mimic joint="gripper_left_joint" multiplier="1"/>
  </joint>
</robot>
