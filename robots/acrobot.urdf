<?xml version="1.0"?>
<!-- The acrobot of Spong (1995), "The swing up control problem for the Acrobot", IEEE Control
     Systems 15(1): m1 = m2 = 1 kg, l1 = 1 m, l2 = 2 m, centres of mass at lc1 = 0.5 m and
     lc2 = 1 m, inertias about them I1 = 0.083 and I2 = 0.33 kg m^2, g = 9.8 m/s^2. The
     shoulder is passive (effort 0); the elbow is the actuator (robot.actuated_joints).
     q = (shoulder, elbow) about y, both 0 with the links straight up. -->
<robot name="acrobot">
  <link name="base">
    <visual>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.083" ixy="0" ixz="0" iyy="0.083" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="1"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="20" velocity="100"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 1" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.33" ixy="0" ixz="0" iyy="0.33" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="2"/></geometry>
      <material name="red"><color rgba="0.8 0.2 0.2 1"/></material>
    </visual>
  </link>
</robot>
