<?xml version="1.0"?>
<!-- double_wishbone: encodes shared/vehicles/double_wishbone.json exactly (hardpoints, bodies, joints, spring, damper table,
     bushings, tire, gravity). Every link frame coincides with the vehicle frame (ISO 8855, x forward, y left,
     z up) at design position, so joint origins and element points are hardpoints. Format: models/README.md.
     Source of the data: Hardpoints derived from Project Chrono vehicle data, repository projectchrono/chrono, file data/vehicle/generic/suspension/DoubleWishbone.json (BSD-3 licence), translated by [0, -0.225, +0.326] m (and Chrono spindle y 1.100 -> 1.000 before translation). Masses, inertias, spring, damper, bushings and tire chosen for a compact passenger-car front corner (sprung 450 kg, tire 150000 N/m, body mode near 0.85 Hz, about 900 N s/m of damping at the wheel). -->
<robot name="double_wishbone" xmlns:roadrec="https://github.com/roadrec/roadrec/model">
  <!-- hardpoints: every coordinate below is in the vehicle frame at design position -->
  <roadrec:frames convention="vehicle"/>
  <link name="ground"/>
  <link name="body">
    <inertial><origin xyz="0.0 0.2 0.55" rpy="0 0 0"/><mass value="450.0"/><inertia ixx="120.0" ixy="0" ixz="0" iyy="200.0" iyz="0" izz="250.0"/></inertial>
  </link>
  <link name="uca">
    <inertial><origin xyz="-0.196 0.42 0.571" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.0172" ixy="0" ixz="0" iyy="0.0055" iyz="0" izz="0.0224"/></inertial>
  </link>
  <link name="lca">
    <inertial><origin xyz="-0.04 0.414 0.102" rpy="0 0 0"/><mass value="6.0"/><inertia ixx="0.0562" ixy="0" ixz="0" iyy="0.0771" iyz="0" izz="0.1322"/></inertial>
  </link>
  <link name="upright">
    <inertial><origin xyz="-0.04 0.655 0.3" rpy="0 0 0"/><mass value="9.0"/><inertia ixx="0.0889" ixy="0" ixz="0" iyy="0.0941" iyz="0" izz="0.0182"/></inertial>
  </link>
  <link name="wheel">
    <inertial><origin xyz="-0.04 0.775 0.3" rpy="0 0 0"/><mass value="46.0"/><inertia ixx="1.1" ixy="0" ixz="0" iyy="1.8" iyz="0" izz="1.1"/></inertial>
  </link>
  <joint name="body_slider" type="prismatic">
    <parent link="ground"/><child link="body"/>
    <origin xyz="0.0 0.2 0.55" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-1" upper="1" effort="0" velocity="0"/>
  </joint>
  <joint name="lca_pivot" type="revolute">
    <parent link="body"/><child link="lca"/>
    <origin xyz="0.199 0.254 0.12" rpy="0 0 0"/>
    <axis xyz="0.99213693 -0.124536016 -0.012453602"/>
    <limit lower="-1" upper="1" effort="0" velocity="0"/>
  </joint>
  <joint name="uca_pivot" type="revolute">
    <parent link="body"/><child link="uca"/>
    <origin xyz="-0.16 0.314 0.569" rpy="0 0 0"/>
    <axis xyz="0.965369956 -0.258870156 -0.032358769"/>
    <limit lower="-1" upper="1" effort="0" velocity="0"/>
  </joint>
  <joint name="lca_balljoint" type="spherical">
    <parent link="lca"/><child link="upright"/>
    <origin xyz="-0.04 0.673 0.061" rpy="0 0 0"/>
  </joint>
  <joint name="wheel_mount" type="fixed">
    <parent link="upright"/><child link="wheel"/>
    <origin xyz="-0.04 0.775 0.3" rpy="0 0 0"/>
  </joint>
  <roadrec:joint name="uca_balljoint" type="spherical" parent="uca" child="upright" xyz="-0.088 0.583 0.569"/>
  <roadrec:joint name="tierod" type="distance" parent="body" child="upright" point1="-0.279 0.254 0.3" point2="-0.22 0.673 0.3"/>
  <roadrec:spring name="spring" body1="body" point1="-0.064 0.434 0.42" body2="lca" point2="-0.04 0.493 0.12" stiffness_n_per_m="55829.4" free_length_m="0.4642706"/>
  <roadrec:damper name="damper" body1="body" point1="-0.088 0.374 0.719" body2="lca" point2="-0.04 0.493 0.12">
    <roadrec:point velocity_mps="-1.5" force_n="-1524.856"/>
    <roadrec:point velocity_mps="-1.0" force_n="-1054.866"/>
    <roadrec:point velocity_mps="-0.5" force_n="-584.876"/>
    <roadrec:point velocity_mps="-0.3" force_n="-396.88"/>
    <roadrec:point velocity_mps="-0.2" force_n="-302.882"/>
    <roadrec:point velocity_mps="-0.1" force_n="-208.884"/>
    <roadrec:point velocity_mps="-0.05" force_n="-104.442"/>
    <roadrec:point velocity_mps="-0.025" force_n="-52.221"/>
    <roadrec:point velocity_mps="0.0" force_n="0.0"/>
    <roadrec:point velocity_mps="0.025" force_n="121.675"/>
    <roadrec:point velocity_mps="0.05" force_n="243.35"/>
    <roadrec:point velocity_mps="0.1" force_n="486.701"/>
    <roadrec:point velocity_mps="0.2" force_n="705.716"/>
    <roadrec:point velocity_mps="0.3" force_n="924.731"/>
    <roadrec:point velocity_mps="0.5" force_n="1362.762"/>
    <roadrec:point velocity_mps="1.0" force_n="2457.839"/>
    <roadrec:point velocity_mps="1.5" force_n="3552.915"/>
  </roadrec:damper>
  <roadrec:tire body="wheel" centre="-0.04 0.775 0.3" stiffness_n_per_m="150000.0" unloaded_radius_m="0.333616" road_point="-0.04 0.775 0.0" lift_off="false"/>
  <roadrec:gravity xyz="0.0 0.0 -9.81"/>
  <roadrec:sensor name="body" link="body" xyz="0.0 0.2 0.55"/>
  <roadrec:sensor name="wheel" link="wheel" xyz="-0.04 0.775 0.3"/>
</robot>
