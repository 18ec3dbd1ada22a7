<?xml version="1.0"?>
<!-- models/quarter_car.urdf written as standard URDF (no roadrec:frames declaration): each joint
     origin is the child frame in the parent's frame, with rotations that change nothing physical
     (a yaw of the body frame, the wheel frame rolled upside down, its slider axis given in it),
     and every element point in its link's frame. tests/cli.rs checks that it has the same modes
     and equilibrium as the hardpoint form. -->
<robot name="quarter_car_standard" xmlns:roadrec="https://github.com/roadrec/roadrec/model">
  <link name="ground"/>
  <link name="body">
    <inertial><origin xyz="0 0 0"/><mass value="500"/><inertia ixx="100" ixy="0" ixz="0" iyy="100" iyz="0" izz="100"/></inertial>
  </link>
  <link name="wheel">
    <inertial><origin xyz="0 0 0"/><mass value="50"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="body_slider" type="prismatic">
    <parent link="ground"/><child link="body"/>
    <origin xyz="0 0 0.6" rpy="0 0 0.7"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="wheel_slider" type="prismatic">
    <parent link="body"/><child link="wheel"/>
    <origin xyz="0 0 -0.3" rpy="3.141592653589793 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <roadrec:spring name="spring" body1="body" point1="0 0 0" body2="wheel" point2="0 0 0" stiffness_n_per_m="18000" free_length_m="0.5725"/>
  <roadrec:damper name="damper" body1="body" point1="0 0 0" body2="wheel" point2="0 0 0">
    <roadrec:point velocity_mps="-1" force_n="-1500"/>
    <roadrec:point velocity_mps="1" force_n="1500"/>
  </roadrec:damper>
  <roadrec:tire body="wheel" centre="0 0 0" stiffness_n_per_m="150000" unloaded_radius_m="0.33597" road_point="0 0 0"/>
  <roadrec:sensor name="body" link="body" xyz="0 0 0"/>
  <roadrec:sensor name="wheel" link="wheel" xyz="0 0 0"/>
</robot>
