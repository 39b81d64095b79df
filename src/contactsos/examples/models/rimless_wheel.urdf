<?xml version="1.0"?>
<!-- The rimless wheel of contactsos.examples.rimless_wheel (m = 1 kg, I = 0.1 kg m², l ≈ 1 m,
     α ≈ π/8): a hub on a planar base written as joints x (prismatic along x), z (prismatic
     along z) and theta (about −y, so that θ > 0 turns the spokes forward as in the example).
     The feet are the points (±0.3828125, 0, −0.923828125) of the wheel, on the 2⁻¹⁰ m grid.
     from_multibody(path, contacts=FEET, mu=1.0) gives the example's model. -->
<robot name="rimless_wheel">
  <link name="carriage_x"/>
  <link name="carriage_z"/>
  <link name="wheel">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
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
    <parent link="carriage_z"/><child link="wheel"/><axis xyz="0 -1 0"/>
  </joint>
</robot>
