<?xml version="1.0"?>
<!-- quarter_car: the thesis's simple linear suspension model (Hu 2015, Fig. 5.2) with Table 4.1's values:
     sprung mass 500 kg and unsprung mass 50 kg on vertical translational joints, linear spring 18000 N/m,
     linear damper 1500 N s/m (a two-point table, extrapolated linearly), tire spring 150000 N/m.
     Design position is the static equilibrium: spring free length 0.3 + 500 * 9.81 / 18000 = 0.5725 m,
     tire unloaded radius 0.3 + 550 * 9.81 / 150000 = 0.33597 m. Inertias are immaterial (the translational
     joints lock every rotation) but must be physical. Format: models/README.md. -->
<robot name="quarter_car" xmlns:roadrec="https://github.com/roadrec/roadrec/model">
  <!-- hardpoints: every coordinate below is in the vehicle frame at design position -->
  <roadrec:frames convention="vehicle"/>
  <link name="ground"/>
  <link name="body">
    <inertial><origin xyz="0 0 0.6" rpy="0 0 0"/><mass value="500"/><inertia ixx="100" ixy="0" ixz="0" iyy="100" iyz="0" izz="100"/></inertial>
  </link>
  <link name="wheel">
    <inertial><origin xyz="0 0 0.3" rpy="0 0 0"/><mass value="50"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="body_slider" type="prismatic">
    <parent link="ground"/><child link="body"/>
    <origin xyz="0 0 0.6" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="0" velocity="0"/>
  </joint>
  <joint name="wheel_slider" type="prismatic">
    <parent link="body"/><child link="wheel"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="0" velocity="0"/>
  </joint>
  <roadrec:spring name="spring" body1="body" point1="0 0 0.6" body2="wheel" point2="0 0 0.3" stiffness_n_per_m="18000" free_length_m="0.5725"/>
  <roadrec:damper name="damper" body1="body" point1="0 0 0.6" body2="wheel" point2="0 0 0.3">
    <roadrec:point velocity_mps="-1" force_n="-1500"/>
    <roadrec:point velocity_mps="1" force_n="1500"/>
  </roadrec:damper>
  <roadrec:tire body="wheel" centre="0 0 0.3" stiffness_n_per_m="150000" unloaded_radius_m="0.33597" road_point="0 0 0" lift_off="false"/>
  <roadrec:gravity xyz="0 0 -9.81"/>
  <roadrec:sensor name="body" link="body" xyz="0 0 0.6"/>
  <roadrec:sensor name="wheel" link="wheel" xyz="0 0 0.3"/>
</robot>
