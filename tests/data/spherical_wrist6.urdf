<?xml version="1.0"?>
<!-- A generic six-axis arm with a spherical wrist (joints 4-6 meet at one point) and the tool
     on joint 6's axis, 0.08 m past the wrist centre: a test arm, not a vendor model. -->
<robot name="sph6">
  <link name="base_link"/>
  <link name="l1"><inertial><mass value="20"/><origin xyz="0 0 0.1"/><inertia ixx="0.5" iyy="0.5" izz="0.3" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="15"/><origin xyz="0 0 0.3"/><inertia ixx="0.6" iyy="0.6" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><mass value="8"/><origin xyz="0.15 0 0"/><inertia ixx="0.1" iyy="0.2" izz="0.2" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l4"><inertial><mass value="4"/><origin xyz="0.2 0 0"/><inertia ixx="0.02" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l5"><inertial><mass value="2"/><origin xyz="0 0 0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l6"><inertial><mass value="0.5"/><origin xyz="0.02 0 0"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="l1"/><origin xyz="0 0 0.29"/><axis xyz="0 0 1"/><limit lower="-6.2" upper="6.2" effort="300" velocity="4.4"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.05 0 0.1"/><axis xyz="0 1 0"/><limit lower="-6.2" upper="6.2" effort="300" velocity="4.4"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 0.56"/><axis xyz="0 1 0"/><limit lower="-6.2" upper="6.2" effort="150" velocity="4.4"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0 0 0.035"/><axis xyz="1 0 0"/><limit lower="-6.2" upper="6.2" effort="50" velocity="7"/></joint>
  <joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/><origin xyz="0.515 0 0"/><axis xyz="0 1 0"/><limit lower="-6.2" upper="6.2" effort="40" velocity="7"/></joint>
  <joint name="j6" type="revolute"><parent link="l5"/><child link="l6"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/><limit lower="-6.2" upper="6.2" effort="20" velocity="7"/></joint>
  <joint name="jt" type="fixed"><parent link="l6"/><child link="tool"/><origin xyz="0.08 0 0" rpy="0 1.5707963 0"/></joint>
</robot>
