<?xml version="1.0" encoding="utf-8"?>
<!--
  Universal Robots UR5 (CB3), kinematics and inertias of ros-industrial/universal_robot
  (ur_description, kinetic-devel, BSD licence), as shipped by the example-robot-data package
  (robots/ur_description/urdf/ur5_robot.urdf). Visual and collision meshes, Gazebo and
  transmission elements removed: the planner uses the kinematic tree, the inertias and the
  joint limits. The <collision> boxes (1 to 3 per link) contain the vendor collision meshes
  (meshes/ur5/collision/*.stl): each is the bounding box of the mesh's surface within a slab
  along the link's long axis, padded by 1 mm (tests/planner/test_cell_plan.py checks it); they
  do not change the dynamics (pinocchio reads the inertias from <inertial>). Limits as published: effort 150 N·m (base, shoulder, elbow) and
  28 N·m (wrists); velocity 3.15 rad/s and 3.2 rad/s; positions ±2π (elbow ±π).
-->
<robot name="ur5">
  <link name="base_link">
    <inertial>
      <mass value="4.0" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.0" />
      <inertia ixx="0.00443333156" ixy="0.0" ixz="0.0" iyy="0.00443333156" iyz="0.0" izz="0.0072" />
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0916 0.0055" rpy="0 0 0" />
      <geometry><box size="0.014 0.039 0.019" /></geometry>
    </collision>
    <collision>
      <origin xyz="0.0000 0.0001 0.0090" rpy="0 0 0" />
      <geometry><box size="0.150 0.149 0.027" /></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link" />
    <child link="shoulder_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.0 0.089159" />
    <axis xyz="0 0 1" />
    <limit effort="150.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.15" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="shoulder_link">
    <inertial>
      <mass value="3.7" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.0" />
      <inertia ixx="0.010267495893" ixy="0.0" ixz="0.0" iyy="0.010267495893" iyz="0.0" izz="0.00666" />
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0054 0.0016" rpy="0 0 0" />
      <geometry><box size="0.121 0.133 0.136" /></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link" />
    <child link="upper_arm_link" />
    <origin rpy="0.0 1.57079632679 0.0" xyz="0.0 0.13585 0.0" />
    <axis xyz="0 1 0" />
    <limit effort="150.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.15" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="upper_arm_link">
    <inertial>
      <mass value="8.393" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.28" />
      <inertia ixx="0.22689067591" ixy="0.0" ixz="0.0" iyy="0.22689067591" iyz="0.0" izz="0.0151074" />
    </inertial>
    <collision>
      <origin xyz="-0.0002 0.0017 0.2126" rpy="0 0 0" />
      <geometry><box size="0.122 0.136 0.547" /></geometry>
    </collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link" />
    <child link="forearm_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 -0.1197 0.425" />
    <axis xyz="0 1 0" />
    <limit effort="150.0" lower="-3.14159265359" upper="3.14159265359" velocity="3.15" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="forearm_link">
    <inertial>
      <mass value="2.275" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.25" />
      <inertia ixx="0.049443313556" ixy="0.0" ixz="0.0" iyy="0.049443313556" iyz="0.0" izz="0.004095" />
    </inertial>
    <collision>
      <origin xyz="0.0003 0.0074 0.0093" rpy="0 0 0" />
      <geometry><box size="0.119 0.097 0.137" /></geometry>
    </collision>
    <collision>
      <origin xyz="0.0001 0.0001 0.2111" rpy="0 0 0" />
      <geometry><box size="0.078 0.078 0.272" /></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0000 -0.0048 0.3885" rpy="0 0 0" />
      <geometry><box size="0.080 0.107 0.088" /></geometry>
    </collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link" />
    <child link="wrist_1_link" />
    <origin rpy="0.0 1.57079632679 0.0" xyz="0.0 0.0 0.39225" />
    <axis xyz="0 1 0" />
    <limit effort="28.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.2" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="wrist_1_link">
    <inertial>
      <mass value="1.219" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.0" />
      <inertia ixx="0.111172755531" ixy="0.0" ixz="0.0" iyy="0.111172755531" iyz="0.0" izz="0.21942" />
    </inertial>
    <collision>
      <origin xyz="0.0001 0.0900 -0.0048" rpy="0 0 0" />
      <geometry><box size="0.080 0.088 0.107" /></geometry>
    </collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link" />
    <child link="wrist_2_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.093 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="28.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.2" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="wrist_2_link">
    <inertial>
      <mass value="1.219" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.0" />
      <inertia ixx="0.111172755531" ixy="0.0" ixz="0.0" iyy="0.111172755531" iyz="0.0" izz="0.21942" />
    </inertial>
    <collision>
      <origin xyz="-0.0001 -0.0048 0.0913" rpy="0 0 0" />
      <geometry><box size="0.080 0.107 0.087" /></geometry>
    </collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link" />
    <child link="wrist_3_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.0 0.09465" />
    <axis xyz="0 1 0" />
    <limit effort="28.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.2" />
    <dynamics damping="0.0" friction="0.0" />
  </joint>
  <link name="wrist_3_link">
    <inertial>
      <mass value="0.1879" />
      <origin rpy="0 0 0" xyz="0.0 0.0 0.0" />
      <inertia ixx="0.0171364731454" ixy="0.0" ixz="0.0" iyy="0.0171364731454" iyz="0.0" izz="0.033822" />
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0646 0.0027" rpy="0 0 0" />
      <geometry><box size="0.078 0.037 0.083" /></geometry>
    </collision>
  </link>
  <joint name="ee_fixed_joint" type="fixed">
    <parent link="wrist_3_link" />
    <child link="ee_link" />
    <origin rpy="0.0 0.0 1.57079632679" xyz="0.0 0.0823 0.0" />
  </joint>
  <link name="ee_link">
    <inertial>
      <mass value="0" />
      <origin rpy="0 0 0" xyz="0 0 0" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
  </link>
  <link name="base">
    <inertial>
      <mass value="0" />
      <origin rpy="0 0 0" xyz="0 0 0" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
  </link>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <origin rpy="0 0 -3.14159265359" xyz="0 0 0" />
    <parent link="base_link" />
    <child link="base" />
  </joint>
  <link name="tool0">
    <inertial>
      <mass value="0" />
      <origin rpy="0 0 0" xyz="0 0 0" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
  </link>
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <origin rpy="-1.57079632679 0 0" xyz="0 0.0823 0" />
    <parent link="wrist_3_link" />
    <child link="tool0" />
  </joint>
  <link name="world" />
  <joint name="world_joint" type="fixed">
    <parent link="world" />
    <child link="base_link" />
    <origin rpy="0.0 0.0 0.0" xyz="0.0 0.0 0.0" />
  </joint>
</robot>
