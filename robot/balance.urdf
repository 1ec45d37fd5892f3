<?xml version="1.0"?>
<!--
  balance's robot: the two-wheeled self-balancing robot of the paper (Rahman et al.), as a
  URDF for tools that read one (ROS, Gazebo, Rerun's URDF loader). Three links, as in the
  paper: a chassis and two wheels on continuous joints.

  Frames: x forward, y to the left (the axle), z up; the chassis frame sits on the axle's
  centre, so with the wheels on the ground it is r = 0.0316 m above it.

  Where the numbers come from:
  - wheels: the paper's URDF snippet, cylinder radius 0.0316 m, length (width) 0.037 m, mass
    0.0377 kg each (2 x 0.0377 = M = 0.0754 kg, the paper's cart mass); the wheel's centre at
    y = 0.110 m, z = 0.0316 m, the snippet's (commented-out) origin. Their inertias are a solid
    cylinder's; the plant neglects wheel inertia by default (model.wheel_inertia_kgm2 = 0).
  - chassis: its centre of mass l = 0.157 m above the axle and its inertia about the axle's
    axis I = 0.01094 kg m2 (the paper's table); mass m = 1.0 kg, which the paper omits
    (DESIGN.md). The box is ours: 2 l tall so that its centre is the centre of mass, 0.06 m
    deep and 0.15 m wide (it fits between the wheels); ixx and izz are that box's.

  The logger draws the same robot with Rerun primitives (services/logger/src/robot.rs); a unit
  test there checks that its dimensions are these.
-->
<robot name="balance">
  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0.157" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.010091" ixy="0" ixz="0" iyy="0.01094" iyz="0" izz="0.002175"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.157" rpy="0 0 0"/>
      <geometry>
        <box size="0.06 0.15 0.314"/>
      </geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.157" rpy="0 0 0"/>
      <geometry>
        <box size="0.06 0.15 0.314"/>
      </geometry>
    </collision>
  </link>

  <link name="wheel_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0377"/>
      <inertia ixx="0.00001371" ixy="0" ixz="0" iyy="0.00001882" iyz="0" izz="0.00001371"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry>
        <cylinder radius="0.0316" length="0.037"/>
      </geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry>
        <cylinder radius="0.0316" length="0.037"/>
      </geometry>
    </collision>
  </link>

  <link name="wheel_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0377"/>
      <inertia ixx="0.00001371" ixy="0" ixz="0" iyy="0.00001882" iyz="0" izz="0.00001371"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry>
        <cylinder radius="0.0316" length="0.037"/>
      </geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry>
        <cylinder radius="0.0316" length="0.037"/>
      </geometry>
    </collision>
  </link>

  <!-- Positive joint angles turn a wheel so that the robot rolls forward (+x). -->
  <joint name="wheel_left_joint" type="continuous">
    <parent link="chassis"/>
    <child link="wheel_left"/>
    <origin xyz="0 0.110 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <joint name="wheel_right_joint" type="continuous">
    <parent link="chassis"/>
    <child link="wheel_right"/>
    <origin xyz="0 -0.110 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
