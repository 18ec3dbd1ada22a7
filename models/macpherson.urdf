<?xml version="1.0"?>
<!-- macpherson: encodes shared/vehicles/macpherson.json exactly (hardpoints, bodies, joints, spring, damper table,
     bushings, tire, gravity). Every link frame coincides with the vehicle frame (ISO 8855, x forward, y left,
     z up) at design position, so joint origins and element points are hardpoints. Format: models/README.md.
     Source of the data: Hardpoints derived from Project Chrono vehicle data, repository projectchrono/chrono, file data/vehicle/generic/suspension/MacPhersonStrut.json (BSD-3 licence), translated by [0, -0.225, +0.326] m (and Chrono spindle y 1.100 -> 1.000 before translation). Masses, inertias, spring, damper, bushings and tire chosen for a compact passenger-car front corner (sprung 450 kg, tire 150000 N/m, body mode near 0.85 Hz, about 900 N s/m of damping at the wheel). -->
<robot name="macpherson" xmlns:roadrec="https://github.com/roadrec/roadrec/model">
  <!-- hardpoints: every coordinate below is in the vehicle frame at design position -->
  <roadrec:frames convention="vehicle"/>
  <link name="ground"/>
  <link name="body">
    <inertial><origin xyz="0.0 0.2 0.55" rpy="0 0 0"/><mass value="450.0"/><inertia ixx="120.0" ixy="0" ixz="0" iyy="200.0" iyz="0" izz="250.0"/></inertial>
  </link>
  <link name="strut_rod">
    <inertial><origin xyz="-0.102949 0.580086 0.807782" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.0005"/></inertial>
  </link>
  <link name="upright">
    <inertial><origin xyz="-0.045 0.69 0.38" rpy="0 0 0"/><mass value="11.0"/><inertia ixx="0.12" ixy="0" ixz="0" iyy="0.12" iyz="0" izz="0.03"/></inertial>
  </link>
  <link name="lca">
    <inertial><origin xyz="-0.031 0.421 0.17" rpy="0 0 0"/><mass value="5.0"/><inertia ixx="0.0264" ixy="0" ixz="0" iyy="0.0595" iyz="0" izz="0.0332"/></inertial>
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
  <joint name="lca_balljoint" type="spherical">
    <parent link="lca"/><child link="upright"/>
    <origin xyz="-0.021654 0.715577 0.151972" rpy="0 0 0"/>
  </joint>
  <joint name="wheel_mount" type="fixed">
    <parent link="upright"/><child link="wheel"/>
    <origin xyz="-0.04 0.775 0.3" rpy="0 0 0"/>
  </joint>
  <joint name="lca_on_bushings" type="floating">
    <parent link="body"/><child link="lca"/>
    <origin xyz="-0.031 0.421 0.17" rpy="0 0 0"/>
  </joint>
  <roadrec:joint name="strut_top_mount" type="universal" parent="body" child="strut_rod" xyz="-0.115 0.56 0.905" axis1="0.992404194 -0.0 0.123019979" axis2="-0.024709284 0.979620805 0.199330202"/>
  <roadrec:joint name="strut_slide" type="cylindrical" parent="strut_rod" child="upright" xyz="-0.074025 0.628292 0.574454" axis="-0.120512931 -0.200855865 0.972179796"/>
  <roadrec:joint name="tierod" type="distance" parent="body" child="upright" point1="-0.3 0.295 0.267" point2="-0.237376 0.66995 0.309946"/>
  <roadrec:spring name="spring" body1="body" point1="-0.115 0.56 0.905" body2="upright" point2="-0.074025 0.628292 0.574454" stiffness_n_per_m="12161.6" free_length_m="0.7279018"/>
  <roadrec:damper name="damper" body1="body" point1="-0.115 0.56 0.905" body2="upright" point2="-0.074025 0.628292 0.574454">
    <roadrec:point velocity_mps="-1.5" force_n="-441.407"/>
    <roadrec:point velocity_mps="-1.0" force_n="-305.357"/>
    <roadrec:point velocity_mps="-0.5" force_n="-169.307"/>
    <roadrec:point velocity_mps="-0.3" force_n="-114.887"/>
    <roadrec:point velocity_mps="-0.2" force_n="-87.677"/>
    <roadrec:point velocity_mps="-0.1" force_n="-60.467"/>
    <roadrec:point velocity_mps="-0.05" force_n="-30.233"/>
    <roadrec:point velocity_mps="-0.025" force_n="-15.117"/>
    <roadrec:point velocity_mps="0.0" force_n="0.0"/>
    <roadrec:point velocity_mps="0.025" force_n="35.222"/>
    <roadrec:point velocity_mps="0.05" force_n="70.444"/>
    <roadrec:point velocity_mps="0.1" force_n="140.888"/>
    <roadrec:point velocity_mps="0.2" force_n="204.287"/>
    <roadrec:point velocity_mps="0.3" force_n="267.686"/>
    <roadrec:point velocity_mps="0.5" force_n="394.485"/>
    <roadrec:point velocity_mps="1.0" force_n="711.482"/>
    <roadrec:point velocity_mps="1.5" force_n="1028.479"/>
  </roadrec:damper>
  <roadrec:bushing name="lca_front_bushing" body1="body" body2="lca" xyz="0.22 0.295 0.17" frame="0.999021409 0.024975535 -0.036502705 -0.024992191 0.999687646 0.0 0.036491304 0.000912283 0.999333554" stiffness="800000.0 3000000.0 3000000.0 60.0 1500.0 1500.0" damping="800.0 1500.0 1500.0 0.5 2.0 2.0"/>
  <roadrec:bushing name="lca_rear_bushing" body1="body" body2="lca" xyz="-0.3 0.282 0.189" frame="0.999021409 0.024975535 -0.036502705 -0.024992191 0.999687646 0.0 0.036491304 0.000912283 0.999333554" stiffness="600000.0 1500000.0 1500000.0 60.0 1000.0 1000.0" damping="600.0 1000.0 1000.0 0.5 2.0 2.0"/>
  <roadrec:tire body="wheel" centre="-0.04 0.775 0.3" stiffness_n_per_m="150000.0" unloaded_radius_m="0.33355" road_point="-0.04 0.775 0.0" lift_off="false"/>
  <roadrec:gravity xyz="0.0 0.0 -9.81"/>
  <roadrec:sensor name="body" link="body" xyz="0.0 0.2 0.55"/>
  <roadrec:sensor name="wheel" link="wheel" xyz="-0.04 0.775 0.3"/>
</robot>
