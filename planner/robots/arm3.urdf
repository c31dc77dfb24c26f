<?xml version="1.0"?>
<!--
  arm3: cycletime's built-in reference robot.
  A 3-DOF anthropomorphic arm (waist about z, shoulder and elbow about y) sized like the first three
  axes of a ~10 kg-payload industrial arm (reach ~1.3 m from the shoulder). The wrist, its motors and
  a 10 kg tool are lumped into the fixed "tool0" link at the wrist centre. Masses and inertias are
  those of hollow cast links of that size; torque limits are chosen so that gravity uses roughly half
  of the shoulder and elbow torque with the arm stretched out, as on real arms of this class.
  Collision shapes are simple primitives around each link (the tool0 link, the tool point
  itself, has none: a task gives its tool as robot.tool_geometry); they do not change the
  dynamics. Units: m, kg, kg*m^2, N*m, rad, rad/s.
-->
<robot name="arm3">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1"/>
      <mass value="60.0"/>
      <inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.2"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.22" length="0.2"/></geometry>
    </collision>
  </link>

  <joint name="waist" type="revolute">
    <parent link="base_link"/>
    <child link="turret"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="500.0" velocity="3.0"/>
  </joint>

  <link name="turret">
    <inertial>
      <origin xyz="0.05 0 0.30"/>
      <mass value="45.0"/>
      <inertia ixx="1.20" ixy="0" ixz="0.05" iyy="1.30" iyz="0" izz="0.90"/>
    </inertial>
    <collision>
      <origin xyz="0.05 0 0.32" rpy="0 0 0"/>
      <geometry><cylinder radius="0.2" length="0.24"/></geometry>
    </collision>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="turret"/>
    <child link="upper_arm"/>
    <origin xyz="0.15 0 0.45" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.40" upper="1.90" effort="650.0" velocity="2.8"/>
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 0.30"/>
      <mass value="22.0"/>
      <inertia ixx="0.75" ixy="0" ixz="0" iyy="0.78" iyz="0" izz="0.12"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.66"/></geometry>
    </collision>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.60" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.60" upper="1.80" effort="260.0" velocity="3.2"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.28 0 0.02"/>
      <mass value="16.0"/>
      <inertia ixx="0.10" ixy="0" ixz="0" iyy="0.60" iyz="0" izz="0.60"/>
    </inertial>
    <collision>
      <origin xyz="0.28 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.07" length="0.6"/></geometry>
    </collision>
  </link>

  <joint name="wrist_fixed" type="fixed">
    <parent link="forearm"/>
    <child link="tool0"/>
    <origin xyz="0.65 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool0">
    <inertial>
      <origin xyz="0.05 0 0"/>
      <mass value="12.0"/>
      <inertia ixx="0.06" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.08"/>
    </inertial>
  </link>
</robot>
