<?xml version="1.0"?>
<!--
  The 2-DOF arm of Khan (2015), chapters 3 and 5 (section 5.6 simulation model).

  * Point masses m1 = 2 kg and m2 = 1 kg at the ends of links of lengths
    l1 = l2 = 0.5 m; joint 1 between ground and link 1, joint 2 between the links.
  * The arm moves in the vertical x-z plane of the world; gravity acts along -z
    (the URDF convention). The workbench sets |g| = 9.8 m/s^2 on the Pinocchio
    model for this robot (Pinocchio's default is 9.81): its gravity entry in the
    [tool.workbench.robots] table of pyproject.toml.
  * q = 0 is the arm stretched horizontally along +x. Both joint axes are -y, so
    a positive angle rotates +x towards +z: positive angles raise the arm,
    angles are measured from the horizontal as in the thesis, and q2 is
    relative to link 1.

  How point masses are represented: each link's <inertial> puts the whole mass at
  the link end (origin xyz = "l 0 0") with a zero rotational inertia about that
  centre of mass (all six entries 0). A rigid body of mass m whose inertia about
  its centre of mass is zero is exactly a point mass: its spatial inertia about
  the joint frame is m [c]x^T [c]x in rotation and m c in first moment, nothing
  else. So the model Pinocchio derives from this file (M, h, g, J) is exactly the
  point-mass model of the thesis, not an approximation by small bodies; the zero
  inertia is positive semi-definite and physically consistent (the triangle
  inequalities hold with equality), which the workbench's validation accepts.

  The "tip" link is massless and attached by a fixed joint at the end of link 2;
  Pinocchio merges it into link 2 as a frame. It is the end-effector frame of
  (3.25) on which Fext acts.
-->
<robot name="thesis_arm">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tip"/>
</robot>
