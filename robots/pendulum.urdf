<?xml version="1.0"?>
<!-- The seed paper's inverted pendulum: m = l = 1, a point mass on a massless link,
     one revolute joint about y. q = 0 is upright (the mass straight above the pivot). -->
<robot name="pendulum">
  <link name="base">
    <visual>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
  </link>
  <joint name="pendulum_joint" type="revolute">
    <parent link="base"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="5" velocity="100"/>
  </joint>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 1" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="1"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 1" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
      <material name="red"><color rgba="0.8 0.2 0.2 1"/></material>
    </visual>
  </link>
</robot>
