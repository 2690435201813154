<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="tool" params="parent offset">
    <link name="tool"/>
    <joint name="tool_joint" type="fixed">
      <parent link="${parent}"/>
      <child link="tool"/>
      <origin xyz="${offset} 0 0"/>
    </joint>
  </xacro:macro>
</robot>
