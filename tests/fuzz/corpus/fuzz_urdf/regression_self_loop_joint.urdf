#base a
<robot name="r">
  <link name="base"/>
  <link name="a"/>
  <joint name="j" type="revolute"><parent link="a"/><child link="a"/><axis xyz="0 0 1"/><limit effort="1" velocity="1"/></joint>
</robot>
