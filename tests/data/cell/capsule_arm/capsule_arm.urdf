<?xml version="1.0"?>
<!-- A planar two-link arm with primitive and mesh collision geometry, for the planner.cell tests.
     Both joints turn about y; at q = 0 the arm points along +x at z = 1 m.
     link1: capsule r 0.05 from x = 0 to 0.5 (its axis) of joint1's frame;
     link2: capsule r 0.04 from x = 0 to 0.4 of joint2's frame (joint2 at x = 0.5);
     hand (fixed to link2 at x = 0.45): a 0.05 m cube mesh (hand.obj, 0.2 m, scaled 0.25);
     tip: a pure frame at x = 0.5 of link2 (the tool frame). -->
<robot name="capsule_arm">
  <link name="base_link">
    <inertial><mass value="5"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <collision><origin xyz="0 0 0.45" rpy="0 0 0"/><geometry><box size="0.2 0.2 0.9"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="100" velocity="2"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0.25 0 0"/><mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial>
    <collision><origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.05" length="0.5"/></geometry></collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="50" velocity="3"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.2 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <collision><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.04" length="0.4"/></geometry></collision>
  </link>
  <joint name="hand_joint" type="fixed">
    <parent link="link2"/><child link="hand"/><origin xyz="0.45 0 0" rpy="0 0 0"/>
  </joint>
  <link name="hand">
    <inertial><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <collision><geometry><mesh filename="package://capsule_arm/meshes/hand.obj" scale="0.25 0.25 0.25"/></geometry></collision>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/><child link="tip"/><origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
  <link name="camera">
    <inertial><mass value="0.1"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="link1"/><child link="camera"/><origin xyz="0.25 0 0.1" rpy="0 0 0"/>
  </joint>
</robot>
