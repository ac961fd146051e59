<robot name="r2">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.5" rpy="0 0 0"/><mass value="2"/>
    <inertia ixx="0.17" ixy="0" ixz="0" iyy="0.17" iyz="0" izz="0.001"/></inertial>
    <collision><geometry><sphere radius="600.5"/></geometry></collision>
    <collision><geometry><box size="1e9 1e-12 1e-12"/></geometry></collision></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="2" effort="100"/></joint>
  <joint name="t" type="fixed"><parent link="l1"/><child link="tip"/><origin xyz="0 0 0.8"/></joint>
</robot>
