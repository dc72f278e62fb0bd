<?xml version="1.0"?>
<!-- The cart-pole of Barto, Sutton & Anderson (1983), "Neuronlike adaptive elements that can
     solve difficult learning control problems", IEEE SMC 13(5): cart 1.0 kg, pole 0.1 kg with
     half-length l = 0.5 m (a uniform rod of 1 m: inertia m (2l)^2 / 12 about its centre),
     g = 9.8 m/s^2, force on the cart within +-10 N, track +-2.4 m. Friction is left out (as in
     Gymnasium's CartPole). The pole hinge is passive: effort 0, and robot.actuated_joints
     names only the slider. q = (cart x, pole angle), pole angle 0 upright. -->
<robot name="cartpole">
  <link name="world"/>
  <joint name="slider" type="prismatic">
    <parent link="world"/>
    <child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.4" upper="2.4" effort="10" velocity="100"/>
  </joint>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><box size="0.4 0.25 0.15"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
  </joint>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.0083333333333333332" ixy="0" ixz="0" iyy="0.0083333333333333332" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="1"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>
</robot>
