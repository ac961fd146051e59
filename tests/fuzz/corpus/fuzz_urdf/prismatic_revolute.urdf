<robot name="p">
  <link name="a"/>
  <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.1 0 0" rpy="1.5708 0 0"/><mass value="0.5"/><inertia ixx="0.002" ixy="0.0001" ixz="0" iyy="0.003" iyz="0" izz="0.004"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" velocity="1" effort="200"/></joint>
  <joint name="turn" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0 0 0.2" rpy="0 1.5708 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="20"/><dynamics damping="0.1" friction="0.2"/></joint>
</robot>
