<?xml version="1.0"?>
<!-- A planar box, w = 0.4 m wide and h = 0.6 m tall (m = 1 kg, centre of mass at its centre),
     standing on its bottom corners (±0.2, 0, −0.3): joints x, z (prismatic) and theta (about −y).
     contactsos.examples.planar_box loads it. -->
<robot name="planar_box">
  <link name="carriage_x"/>
  <link name="carriage_z"/>
  <link name="box">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.043333333333333335" ixy="0" ixz="0" iyy="0.043333333333333335" iyz="0" izz="0.043333333333333335"/>
    </inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="world"/><child link="carriage_x"/><axis xyz="1 0 0"/>
    <limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/>
  </joint>
  <joint name="z" type="prismatic">
    <parent link="carriage_x"/><child link="carriage_z"/><axis xyz="0 0 1"/>
    <limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/>
  </joint>
  <joint name="theta" type="continuous">
    <parent link="carriage_z"/><child link="box"/><axis xyz="0 -1 0"/>
  </joint>
</robot>
