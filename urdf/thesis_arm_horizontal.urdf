<?xml version="1.0"?>
<!--
  Khan (2015), section 3.2.2, Form I: the 2-DOF arm moving in a horizontal plane,
  so gravity has no effect on the joint torques.

  * Point masses m1 = 2 kg and m2 = 1 kg (the chapter 5 values; Form I writes the
    parameters as P = [m1 l^2, m2 l^2] and does not fix the masses) at the ends of
    links of lengths l1 = l2 = 1 m.
  * Both joint axes are +z (vertical), the links move in the horizontal x-y
    plane, and gravity along -z (URDF convention) is parallel to the axes: g(q) = 0
    is derived, not assumed. q = 0 is the arm stretched along +x; positive angles
    turn it counter-clockwise seen from above.

  How point masses are represented: as in thesis_arm.urdf, each link's <inertial>
  puts the whole mass at the link end with zero rotational inertia about that
  centre of mass, which is exactly a point mass (spatial inertia m [c]x^T [c]x and
  first moment m c about the joint frame); the derived model is exactly the
  point-mass model of the thesis.
-->
<robot name="thesis_arm_horizontal">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tip"/>
</robot>
