<?xml version="1.0"?>
<!-- A test model for a singular mass matrix at run time (issue 19): links a and b have no
     <inertial> (mass 0), only c has mass. When q2 = 0, joint j3 lines up with j1 and
     qd = (1, 0, -1) leaves c still, so M(q) is singular there; j2's range [0.1, 1] rad keeps the
     load-time check (which probes inside the ranges) from seeing it. Used by
     tests/cpp/test_dynamics.cpp and tests/python/test_model_errors.py. -->
<robot name="aligning">
  <link name="base"/>
  <link name="a"/>
  <link name="b"/>
  <link name="c"><inertial><origin xyz="0.1 0 0.1"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="0.1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
