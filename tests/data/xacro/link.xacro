<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <!-- A uniform rod along x: centre of mass at L/2, inertia m L²/12 about y and z. -->
  <xacro:macro name="rod" params="name length mass radius:=0.02">
    <link name="${name}">
      <inertial>
        <origin xyz="${length/2} 0 0"/>
        <mass value="${mass}"/>
        <inertia ixx="${mass*radius**2/2}" ixy="0" ixz="0"
                 iyy="${mass*length**2/12}" iyz="0" izz="${mass*length**2/12}"/>
      </inertial>
    </link>
  </xacro:macro>
</robot>
