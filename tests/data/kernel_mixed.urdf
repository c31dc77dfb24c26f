<?xml version="1.0"?>
<!--
  Test robot for the compiled dynamics kernel (tests/planner/test_robot.py): a continuous joint,
  a revolute joint about a tilted axis (0 0.6 0.8), a prismatic joint on a tilted axis, non-zero
  joint-origin rpy everywhere, rotated inertial frames with off-diagonal inertia, and a fixed joint
  whose child body is merged into its parent. Units: m, kg, kg*m^2, N*m, N, rad, rad/s, m/s.
-->
<robot name="kernel_mixed">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="10.0"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/>
    </inertial>
  </link>

  <joint name="spin" type="continuous">
    <parent link="base_link"/>
    <child link="rotor"/>
    <origin xyz="0.10 -0.05 0.20" rpy="0.10 -0.20 0.30"/>
    <axis xyz="0 0 1"/>
    <limit effort="120.0" velocity="2.5"/>
  </joint>

  <link name="rotor">
    <inertial>
      <origin xyz="0.02 0.03 0.10" rpy="0.2 0.1 -0.3"/>
      <mass value="5.0"/>
      <inertia ixx="0.12" ixy="0.01" ixz="-0.02" iyy="0.10" iyz="0.015" izz="0.08"/>
    </inertial>
  </link>

  <joint name="tilt" type="revolute">
    <parent link="rotor"/>
    <child link="arm"/>
    <origin xyz="0.05 0.10 0.30" rpy="-0.40 0.25 0.60"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-2.0" upper="2.0" effort="90.0" velocity="3.0"/>
  </joint>

  <link name="arm">
    <inertial>
      <origin xyz="0.25 -0.02 0.04" rpy="0.0 0.3 0.1"/>
      <mass value="4.0"/>
      <inertia ixx="0.02" ixy="-0.003" ixz="0.002" iyy="0.09" iyz="0.001" izz="0.10"/>
    </inertial>
  </link>

  <joint name="arm_bracket" type="fixed">
    <parent link="arm"/>
    <child link="bracket"/>
    <origin xyz="0.50 0.0 0.02" rpy="0.3 -0.1 0.2"/>
  </joint>

  <link name="bracket">
    <inertial>
      <origin xyz="0.03 0.01 0.0" rpy="0.1 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.006"/>
    </inertial>
  </link>

  <joint name="slide" type="prismatic">
    <parent link="bracket"/>
    <child link="carriage"/>
    <origin xyz="0.04 0.02 -0.01" rpy="0.30 0.0 -0.20"/>
    <axis xyz="0.48 0.6 0.64"/>
    <limit lower="-0.30" upper="0.50" effort="400.0" velocity="0.8"/>
  </joint>

  <link name="carriage">
    <inertial>
      <origin xyz="0.01 -0.02 0.05" rpy="-0.2 0.4 0.0"/>
      <mass value="2.0"/>
      <inertia ixx="0.010" ixy="0.001" ixz="0" iyy="0.012" iyz="-0.002" izz="0.008"/>
    </inertial>
  </link>

  <joint name="twist" type="revolute">
    <parent link="carriage"/>
    <child link="flange"/>
    <origin xyz="0.0 0.03 0.12" rpy="0.0 -0.50 0.35"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="30.0" velocity="4.0"/>
  </joint>

  <link name="flange">
    <inertial>
      <origin xyz="0.06 0.0 0.01" rpy="0 0 0.5"/>
      <mass value="1.2"/>
      <inertia ixx="0.003" ixy="0" ixz="0.0005" iyy="0.004" iyz="0" izz="0.0045"/>
    </inertial>
  </link>
</robot>
