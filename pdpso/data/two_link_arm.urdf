<?xml version='1.0' encoding='ASCII'?>
<robot name="two_link_arm">
  <link name="world"/>
  <link name="base_link">
    <visual name="base">
      <geometry>
        <box size="0.2 0.2 0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="base">
        <color rgba="0.25 0.25 0.28 1.0"/>
      </material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual name="link1_rod">
      <geometry>
        <cylinder radius="0.03" length="1.0"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link">
        <color rgba="0.55 0.6 0.68 1.0"/>
      </material>
    </visual>
    <visual name="link1_mass">
      <geometry>
        <sphere radius="0.07"/>
      </geometry>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="mass">
        <color rgba="0.85 0.35 0.15 1.0"/>
      </material>
    </visual>
    <collision name="link1_rod">
      <geometry>
        <cylinder radius="0.03" length="1.0"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
    </collision>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual name="link2_rod">
      <geometry>
        <cylinder radius="0.03" length="1.0"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link">
        <color rgba="0.55 0.6 0.68 1.0"/>
      </material>
    </visual>
    <visual name="link2_mass">
      <geometry>
        <sphere radius="0.07"/>
      </geometry>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="mass">
        <color rgba="0.85 0.35 0.15 1.0"/>
      </material>
    </visual>
    <collision name="link2_rod">
      <geometry>
        <cylinder radius="0.03" length="1.0"/>
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
    </collision>
  </link>
  <link name="tool"/>
  <joint name="base" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0.0 0.0"/>
  </joint>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="0.0" velocity="0.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="0.0" velocity="0.0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <material name="link">
    <color rgba="0.55 0.6 0.68 1.0"/>
  </material>
  <material name="mass">
    <color rgba="0.85 0.35 0.15 1.0"/>
  </material>
  <material name="base">
    <color rgba="0.25 0.25 0.28 1.0"/>
  </material>
</robot>
