<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <!-- The tool frame, drawn with a mesh of this package (package://armparts/...). -->
  <xacro:macro name="tool" params="parent offset">
    <link name="tool">
      <visual>
        <geometry><mesh filename="package://armparts/meshes/tip.stl"/></geometry>
      </visual>
    </link>
    <joint name="tool_joint" type="fixed">
      <parent link="${parent}"/>
      <child link="tool"/>
      <origin xyz="${offset} 0 0"/>
    </joint>
  </xacro:macro>
</robot>
