<?xml version="1.0"?>
<!--
  A large flat part for the mobile manipulator: a 1.6 x 0.7 x 0.04 m board on legs, 0.5 m
  high. `surface` is the centre of the top face, z up.
-->
<robot name="table">
  <link name="table_origin"/>
  <link name="top">
    <collision name="top"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.7 1.6 0.04"/></geometry></collision>
    <collision name="legs"><origin xyz="0 0 -0.25" rpy="0 0 0"/><geometry><box size="0.5 1.4 0.46"/></geometry></collision>
  </link>
  <link name="surface"/>
  <joint name="origin_to_top" type="fixed">
    <parent link="table_origin"/><child link="top"/><origin xyz="0 0 0.48" rpy="0 0 0"/>
  </joint>
  <joint name="top_to_surface" type="fixed">
    <parent link="top"/><child link="surface"/><origin xyz="0 0 0.02" rpy="0 0 0"/>
  </joint>
</robot>
