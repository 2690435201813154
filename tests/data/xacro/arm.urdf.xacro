<?xml version="1.0"?>
<!-- A planar 2-link arm written in xacro, for tests/test_xacro.py: an argument with a default,
     properties and math, a macro from an included file and one from a package found through
     the package folders ($(find armparts)). -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="xacro_arm">
  <xacro:arg name="L" default="0.3"/>
  <xacro:arg name="mass" default="1.0"/>
  <xacro:property name="L" value="$(arg L)"/>
  <xacro:property name="m" value="$(arg mass)"/>
  <xacro:include filename="link.xacro"/>
  <xacro:include filename="$(find armparts)/urdf/tool.xacro"/>

  <link name="world"/>
  <xacro:rod name="link1" length="${L}" mass="${m}"/>
  <xacro:rod name="link2" length="${L}" mass="${m/2}"/>
  <joint name="shoulder" type="revolute">
    <parent link="world"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="${-pi}" upper="${pi}" effort="50" velocity="5"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="${L} 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="${-pi/2}" upper="${pi/2}" effort="30" velocity="5"/>
  </joint>
  <xacro:tool parent="link2" offset="${L}"/>
</robot>
