<?xml version="1.0"?>
<!-- jaxwaiter Panda-type 7-joint arm: joint origins, ranges, speed and torque limits as published
     for the Franka Emika Panda; link masses and centres of mass from a published identification
     (Gaz et al., RA-L 2019). ASSUMED: diagonal link inertias of the same order as that identification
     (one-line reason: off-diagonal terms are small and not needed for a stand-in); no joint friction;
     tray: 0.4 kg plate, surface 15 mm above the flange. Meshes are referenced, not shipped. -->
<robot name="panda_type">
  <link name="panda_link0"><visual><geometry><mesh filename="package://franka_description/meshes/visual/link0.dae"/></geometry></visual></link>
  <link name="panda_link1">
    <inertial><origin xyz="0.003875 0.002081 -0.175"/><mass value="4.970684"/><inertia ixx="0.70337" iyy="0.70661" izz="0.009117" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://franka_description/meshes/visual/link1.dae"/></geometry></visual>
  </link>
  <joint name="panda_joint1" type="revolute"><parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/></joint>
  <link name="panda_link2">
    <inertial><origin xyz="-0.003141 -0.02872 0.003495"/><mass value="0.646926"/><inertia ixx="0.007962" iyy="0.02811" izz="0.025995" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://franka_description/meshes/visual/link2.dae"/></geometry></visual>
  </link>
  <joint name="panda_joint2" type="revolute"><parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/></joint>
  <link name="panda_link3">
    <inertial><origin xyz="0.027518 0.039252 -0.066502"/><mass value="3.228604"/><inertia ixx="0.037242" iyy="0.036155" izz="0.01083" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://franka_description/meshes/visual/link3.dae"/></geometry></visual>
  </link>
  <joint name="panda_joint3" type="revolute"><parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/></joint>
  <link name="panda_link4">
    <inertial><origin xyz="-0.05317 0.104419 0.027454"/><mass value="3.587895"/><inertia ixx="0.025853" iyy="0.019552" izz="0.028323" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://franka_description/meshes/visual/link4.dae"/></geometry></visual>
  </link>
  <joint name="panda_joint4" type="revolute"><parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/></joint>
  <link name="panda_link5">
    <inertial><origin xyz="-0.011953 0.041065 -0.038437"/><mass value="1.225946"/><inertia ixx="0.035549" iyy="0.029474" izz="0.008627" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://franka_description/meshes/visual/link5.dae"/></geometry></visual>
  </link>
  <joint name="panda_joint5" type="revolute"><parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/></joint>
  <link name="panda_link6">
    <inertial><origin xyz="0.060149 -0.014117 -0.010517"/><mass value="1.666555"/><inertia ixx="0.001964" iyy="0.004354" izz="0.005433" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://franka_description/meshes/visual/link6.dae"/></geometry></visual>
  </link>
  <joint name="panda_joint6" type="revolute"><parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/></joint>
  <link name="panda_link7">
    <inertial><origin xyz="0.010517 -0.004252 0.061597"/><mass value="0.735522"/><inertia ixx="0.012516" iyy="0.010027" izz="0.004815" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://franka_description/meshes/visual/link7.dae"/></geometry></visual>
  </link>
  <joint name="panda_joint7" type="revolute"><parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/></joint>
  <link name="panda_link8"/>
  <joint name="panda_joint8" type="fixed"><parent link="panda_link7"/><child link="panda_link8"/><origin xyz="0 0 0.107" rpy="0 0 0"/></joint>
  <link name="tray"><inertial><origin xyz="0.08 0 -0.004"/><mass value="0.4"/><inertia ixx="0.0012" iyy="0.0021" izz="0.0033" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tray_mount" type="fixed"><parent link="panda_link8"/><child link="tray"/><origin xyz="0 0 0.015" rpy="0 0 0"/></joint>
</robot>
