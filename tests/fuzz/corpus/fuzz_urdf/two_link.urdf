<robot name="r2">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.5" rpy="0 0 0"/><mass value="2"/>
    <inertia ixx="0.17" ixy="0" ixz="0" iyy="0.17" iyz="0" izz="0.001"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0 0.4" rpy="0.1 0.2 0.3"/><mass value="1.5"/>
    <inertia ixx="0.08" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.0001"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="2" effort="100"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 1" rpy="0 0 0"/><axis xyz="0 1 0"/><limit velocity="2" effort="50"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0 0 0.8"/></joint>
</robot>
