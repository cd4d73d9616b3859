<?xml version="1.0"?>
<!--
  Franka Emika Panda as FrankaKitchen's simulator names it: kinematics and joint limits only
  (no meshes or inertias; apc_rl reads joint order and limits from it).
  Joint origins follow Franka's published kinematics (franka_description); position limits are
  the arm's published ranges; velocity limits are Franka's published maxima: 2.175 rad/s for
  joints 1-4, 2.61 rad/s for joints 5-7, 0.2 m/s per finger. The order of the movable joints here
  is the order of a joint-velocity command (Float64MultiArray).
-->
<robot name="panda_kitchen">
  <link name="panda0_link0"/>
  <link name="panda0_link1"/>
  <link name="panda0_link2"/>
  <link name="panda0_link3"/>
  <link name="panda0_link4"/>
  <link name="panda0_link5"/>
  <link name="panda0_link6"/>
  <link name="panda0_link7"/>
  <link name="panda0_link8"/>
  <link name="panda0_hand"/>
  <link name="panda0_leftfinger"/>
  <link name="panda0_rightfinger"/>

  <joint name="robot:panda0_joint1" type="revolute">
    <parent link="panda0_link0"/><child link="panda0_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="robot:panda0_joint2" type="revolute">
    <parent link="panda0_link1"/><child link="panda0_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <joint name="robot:panda0_joint3" type="revolute">
    <parent link="panda0_link2"/><child link="panda0_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="robot:panda0_joint4" type="revolute">
    <parent link="panda0_link3"/><child link="panda0_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <joint name="robot:panda0_joint5" type="revolute">
    <parent link="panda0_link4"/><child link="panda0_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="robot:panda0_joint6" type="revolute">
    <parent link="panda0_link5"/><child link="panda0_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <joint name="robot:panda0_joint7" type="revolute">
    <parent link="panda0_link6"/><child link="panda0_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="panda0_joint8" type="fixed">
    <parent link="panda0_link7"/><child link="panda0_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <joint name="panda0_hand_joint" type="fixed">
    <parent link="panda0_link8"/><child link="panda0_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.7853982"/>
  </joint>
  <joint name="robot:panda0_finger_joint1" type="prismatic">
    <parent link="panda0_hand"/><child link="panda0_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <joint name="robot:panda0_finger_joint2" type="prismatic">
    <parent link="panda0_hand"/><child link="panda0_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
</robot>
