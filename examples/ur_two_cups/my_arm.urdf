<?xml version="1.0"?>
<!-- Example: a user's own URDF arm (a UR5e-type arm from the Universal Robots published DH
     parameters, link masses and centres of mass; link inertias of solid cylinders). It ends at
     the tool flange: the tray is not part of this file but described in the scenario's [tray]
     table. Visual meshes are referenced but not shipped: geometry is not needed for dynamics. -->
<robot name="my_arm">
  <link name="base_link"><visual><geometry><mesh filename="package://ur_description/meshes/base.stl"/></geometry></visual></link>
  <link name="shoulder_link">
    <inertial><origin xyz="0 -0.00193 0.13689"/><mass value="3.761"/><inertia ixx="0.0104368" iyy="0.0104368" izz="0.0067698" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://ur_description/meshes/shoulder_link.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://ur_description/meshes/shoulder_link_collision.stl"/></geometry></collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute"><parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="150" velocity="3.1416"/></joint>
  <link name="upper_arm_link">
    <inertial><origin xyz="-0.2125 0 0.11336"/><mass value="8.058"/><inertia ixx="0.127384" iyy="0.127384" izz="0.0121877" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://ur_description/meshes/upper_arm_link.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://ur_description/meshes/upper_arm_link_collision.stl"/></geometry></collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute"><parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="150" velocity="3.1416"/></joint>
  <link name="forearm_link">
    <inertial><origin xyz="-0.2422 0 0.0265"/><mass value="2.846"/><inertia ixx="0.0378848" iyy="0.0378848" izz="0.00288157" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://ur_description/meshes/forearm_link.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://ur_description/meshes/forearm_link_collision.stl"/></geometry></collision>
  </link>
  <joint name="elbow_joint" type="revolute"><parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.141592654" upper="3.141592654" effort="150" velocity="3.1416"/></joint>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 -0.01634 0.1315"/><mass value="1.37"/><inertia ixx="0.002192" iyy="0.002192" izz="0.001096" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://ur_description/meshes/wrist_1_link.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://ur_description/meshes/wrist_1_link_collision.stl"/></geometry></collision>
  </link>
  <joint name="wrist_1_joint" type="revolute"><parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.1416"/></joint>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0.01634 0.0979"/><mass value="1.3"/><inertia ixx="0.00208" iyy="0.00208" izz="0.00104" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://ur_description/meshes/wrist_2_link.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://ur_description/meshes/wrist_2_link_collision.stl"/></geometry></collision>
  </link>
  <joint name="wrist_2_joint" type="revolute"><parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.1416"/></joint>
  <link name="wrist_3_link">
    <inertial><origin xyz="0 0 0.098441"/><mass value="0.365"/><inertia ixx="0.000187823" iyy="0.000187823" izz="0.000223563" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://ur_description/meshes/wrist_3_link.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://ur_description/meshes/wrist_3_link_collision.stl"/></geometry></collision>
  </link>
  <joint name="wrist_3_joint" type="revolute"><parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="28" velocity="3.1416"/></joint>
  <link name="flange"/>
  <joint name="flange_fixed" type="fixed"><parent link="wrist_3_link"/><child link="flange"/><origin xyz="0 0 0.0996" rpy="0 0 0"/></joint>
</robot>
