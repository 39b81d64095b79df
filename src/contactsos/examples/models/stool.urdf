<?xml version="1.0"?>
<!-- The three-legged stool of contactsos.examples.stool (m = 2 kg, I_h = I_z = 0.04 kg m²): its
     centre of mass on joints x, y, z (prismatic) and the attitude R_y(θ) R_x(φ) on joints theta
     (about y) and phi (about x), yaw locked. Feet at (r cos γ, r sin γ, −0.36), r = 0.2, γ = 0, ±2π/3. -->
<robot name="stool">
  <link name="carriage_x"/>
  <link name="carriage_y"/>
  <link name="carriage_z"/>
  <link name="gimbal"/>
  <link name="seat">
    <inertial>
      <mass value="2.0"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/>
    </inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="world"/><child link="carriage_x"/><axis xyz="1 0 0"/>
    <limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/>
  </joint>
  <joint name="y" type="prismatic">
    <parent link="carriage_x"/><child link="carriage_y"/><axis xyz="0 1 0"/>
    <limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/>
  </joint>
  <joint name="z" type="prismatic">
    <parent link="carriage_y"/><child link="carriage_z"/><axis xyz="0 0 1"/>
    <limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/>
  </joint>
  <joint name="theta" type="continuous">
    <parent link="carriage_z"/><child link="gimbal"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="phi" type="continuous">
    <parent link="gimbal"/><child link="seat"/><axis xyz="1 0 0"/>
  </joint>
</robot>
