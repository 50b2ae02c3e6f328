<?xml version="1.0"?>
<!-- A vendor-style test robot: every link's collision geometry is a mesh (binary and ASCII
     STL, OBJ, COLLADA in mm), referenced by package:// and by relative paths, with a scale.
     mesh_robot_primitives.urdf is the same robot with the primitives the meshes tessellate
     (see ../make_meshes.py). Visuals use the same meshes with colours. -->
<robot name="mesh_robot">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="base">
    <visual>
      <geometry><mesh filename="package://mesh_robot/meshes/base.stl"/></geometry>
      <material name="grey"/>
    </visual>
    <collision><geometry><mesh filename="package://mesh_robot/meshes/base.stl"/></geometry></collision>
  </link>
  <link name="link1">
    <visual><geometry><mesh filename="../meshes/link1.obj" scale="1 1 2"/></geometry></visual>
    <collision><geometry><mesh filename="../meshes/link1.obj" scale="1 1 2"/></geometry></collision>
  </link>
  <link name="link2">
    <visual>
      <geometry><mesh filename="package://mesh_robot/meshes/link2.dae"/></geometry>
      <material name="orange"><color rgba="1 0.5 0 1"/></material>
    </visual>
    <collision><geometry><mesh filename="package://mesh_robot/meshes/link2.dae"/></geometry></collision>
  </link>
  <link name="tool">
    <collision>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><mesh filename="package://mesh_robot/meshes/tool.stl"/></geometry>
    </collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" velocity="2" effort="100"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="2" effort="100"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="tool"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" velocity="2" effort="100"/>
  </joint>
</robot>
