<?xml version="1.0" encoding="utf-8"?>
<!--
  planar_2r.urdf : planar two-link (2R) arm moving in the vertical x-z plane, a built-in
  test model of safereflex with a closed-form rigid-body model. All numbers are OUR CHOICE
  (illustrative; not a real robot). Drive parameters: planar_2r.drive.toml.

  Units SI. Both joint axes are +y (horizontal), so gravity g = (0, 0, -9.81) m/s^2 acts in
  the plane of motion. q = 0 is the arm stretched straight up (+z). A positive q tilts the
  link from +z towards +x. Base frame = joint-1 frame (joint 1 at the base origin).
  Chain: link base -> joint_1 -> link_1 -> joint_2 -> link_2 -> tip_joint (fixed) -> link tip.

  CLOSED-FORM PARAMETERS (link frames at the joints, link i along its local +z)
    l1  = 1.0  m     l2  = 0.8  m       link lengths (joint 2 at z = l1 in link_1; tip at z = l2 in link_2)
    m1  = 2.0  kg    m2  = 1.5  kg      masses
    lc1 = 0.5  m     lc2 = 0.4  m       COM distance from the link's own joint, on the link axis
    I1  = m1 l1^2/12 = 1/6 kg m^2       rotational inertia about the COM, about the joint axis (y)
    I2  = m2 l2^2/12 = 0.08 kg m^2      (thin rod; same value about x; about the rod axis z a
                                         small m r^2/2 with r = 0.01 m, i.e. 1.0e-4 and 7.5e-5,
                                         so the triangle inequality holds: Ixx + Izz >= Iyy)
    g   = 9.81 m/s^2

  Closed form (q measured from the vertical, s1 = sin q1, s12 = sin(q1+q2), c2 = cos q2):
    tip:     x = l1 s1 + l2 s12,   z = l1 cos q1 + l2 cos(q1+q2)
    M11 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 c2) = 2.486667 + 1.2 c2
    M12 = I2 + m2 (lc2^2 + l1 lc2 c2)                           = 0.32 + 0.6 c2
    M22 = I2 + m2 lc2^2                                          = 0.32
    h = m2 l1 lc2 sin q2 = 0.6 sin q2;  C qd = [ -h (2 qd1 qd2 + qd2^2),  h qd1^2 ]
    gravity (torque the joints must supply, g along -z):
      g1 = -g ((m1 lc1 + m2 l1) s1 + m2 lc2 s12) = -9.81 (2.5 s1 + 0.6 s12)
      g2 = -g m2 lc2 s12                          = -5.886 s12
    M(q) qdd + C qd + g(q) = tau.

  Inertia checks (smallest eigenvalue, worst triangle margin, kg m^2):
    link_1  min eig 1.000e-04  triangle margin 1.000e-04
    link_2  min eig 7.500e-05  triangle margin 7.500e-05
  Total mass 3.5 kg (the base has no inertial: it is fixed and irrelevant).
  Limits (illustrative): +-pi rad (3.141592653589793), 3 rad/s, 100 N m.
-->
<robot name="planar_2r">

  <link name="base"/>

  <joint name="joint_1" type="revolute">
    <parent link="base"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="100"/>
  </joint>

  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0.5" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.166666666667" ixy="0" ixz="0" iyy="0.166666666667" iyz="0" izz="0.0001"/>
    </inertial>
  </link>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.0" effort="100"/>
  </joint>

  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.4" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.08" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="7.5e-05"/>
    </inertial>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link_2"/>
    <child link="tip"/>
    <origin xyz="0 0 0.8" rpy="0 0 0"/>
  </joint>

  <link name="tip"/>

</robot>
