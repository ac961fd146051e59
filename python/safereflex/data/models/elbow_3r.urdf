<?xml version="1.0" encoding="utf-8"?>
<!--
  elbow_3r.urdf : spatial 3R "elbow" arm, a built-in test model of safereflex meant to make
  dynamics tests non-trivial. All numbers are OUR CHOICE (illustrative; not a real robot).
  Drive parameters: elbow_3r.drive.toml.

  Units SI, gravity expected along -z of base.
  Kinematics (all joint rpy = 0, so link frames are parallel to the base at q = 0):
    joint_1  axis +z (vertical), origin (0, 0, 0.10) in the base
    joint_2  axis +y (horizontal "shoulder"), origin (0, 0.06, 0.25) in link 1
    joint_3  axis +y (horizontal "elbow"), origin (0, -0.04, 0.50) in link 2
    tip_joint fixed, origin (0, 0, 0.40) in link 3
  The y offsets put the forearm plane 0.02 m beside the vertical axis (a shoulder offset).
  q = 0 is the arm stretched straight up; tip (flange) at (0, 0.02, 1.25) m.

  Inertials: COMs deliberately off the link axes, inertia tensors with nonzero products of
  inertia, built as R diag(I1, I2, I3) R^T with principal moments that satisfy the triangle
  inequality and principal axes rotated by the rpy below (values then rounded to 7 digits;
  the checks are on the rounded values as written):
    link_1: m 3.0 kg, COM (0.012, -0.018, 0.16) m, principal (0.02, 0.018, 0.006) kg m^2, rpy (0.2, -0.15, 0.3) rad
      -> min eig 6.000e-03, triangle margin 4.000e-03
    link_2: m 2.5 kg, COM (0.015, 0.025, 0.21) m, principal (0.055, 0.05, 0.008) kg m^2, rpy (0.1, 0.25, -0.2) rad
      -> min eig 8.000e-03, triangle margin 3.000e-03
    link_3: m 1.2 kg, COM (-0.01, 0.008, 0.17) m, principal (0.017, 0.015, 0.0025) kg m^2, rpy (-0.3, 0.1, 0.15) rad
      -> min eig 2.500e-03, triangle margin 5.000e-04
  Total mass 6.7 kg (the base has no inertial: it is fixed and irrelevant).
  Limits (illustrative): +-pi rad (3.141592653589793), 3 rad/s, effort 50 / 50 / 20 N m.
  Reference values for regression tests (computed from this file with pinocchio 4.1 and
  cross-checked with an independent numpy model; g = 9.81 along -z; SI units) at
  q = (0.3, -0.7, 1.1) rad, qd = (0.5, -1.0, 1.5) rad/s:
    tip position      -0.164822515 -0.030050547  1.100845491
    M row 1             0.174511729 -0.052828909 -0.008812291
    M row 2            -0.052828909  0.611991667  0.100284339
    M row 3            -0.008812291  0.100284339  0.048670290
    g(q)                0.000000000  6.157488868 -0.670892263
    C(q,qd) qd          0.137367221  0.125814392  0.099625245
  (C(q,qd) qd = Coriolis/centrifugal torques; M(q) qdd + C qd + g = tau.)
-->
<robot name="elbow_3r">

  <link name="base"/>

  <joint name="joint_1" type="revolute">
    <parent link="base"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="50"/>
  </joint>

  <link name="link_1">
    <inertial>
      <origin xyz="0.012 -0.018 0.16" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.01970544" ixy="0.0003249021" ixz="0.001226658" iyy="0.01751886" iyz="0.002797732" izz="0.006775702"/>
    </inertial>
  </link>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0.06 0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="50"/>
  </joint>

  <link name="link_2">
    <inertial>
      <origin xyz="0.015 0.025 0.21" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.05244943" ixy="0.0004508046" ixz="-0.01014048" iyy="0.04928078" iyz="0.006180152" izz="0.01126979"/>
    </inertial>
  </link>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 -0.04 0.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="20"/>
  </joint>

  <link name="link_3">
    <inertial>
      <origin xyz="-0.01 0.008 0.17" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.01690442" ixy="0.0001004985" ixz="-0.0007922229" iyy="0.01387029" iyz="-0.003670995" izz="0.00372529"/>
    </inertial>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link_3"/>
    <child link="tip"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
  </joint>

  <link name="tip"/>

</robot>
