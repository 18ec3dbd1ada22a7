<?xml version="1.0"?>
<!-- quarter_car_standard.urdf as a ROS tool would write it: visual, collision and material
     tags, joint limits and dynamics, a transmission and a gazebo block (all ignored by roadrec),
     and the body accelerometer on a massless `imu_link` fixed to the body, turned and offset as
     an IMU mount is. Fixed joints merge links into one rigid body, so the massless link is valid
     and the mechanism is the standard file's. tests/cli.rs checks its modes and equilibrium. -->
<robot name="quarter_car_ros" xmlns:roadrec="https://github.com/roadrec/roadrec/model">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="ground"/>
  <link name="body">
    <visual><geometry><box size="1 1 0.3"/></geometry><material name="grey"/></visual>
    <collision><geometry><box size="1 1 0.3"/></geometry></collision>
    <inertial><origin xyz="0 0 0"/><mass value="500"/><inertia ixx="100" ixy="0" ixz="0" iyy="100" iyz="0" izz="100"/></inertial>
  </link>
  <link name="imu_link"/>
  <link name="wheel">
    <visual><geometry><cylinder radius="0.336" length="0.2"/></geometry></visual>
    <inertial><origin xyz="0 0 0"/><mass value="50"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="body_slider" type="prismatic">
    <parent link="ground"/><child link="body"/>
    <origin xyz="0 0 0.6" rpy="0 0 0.7"/><axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="1e5" velocity="10"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="imu_mount" type="fixed">
    <parent link="body"/><child link="imu_link"/>
    <origin xyz="0.2 0.1 0.05" rpy="0 0 1.5707963267948966"/>
  </joint>
  <joint name="wheel_slider" type="prismatic">
    <parent link="body"/><child link="wheel"/>
    <origin xyz="0 0 -0.3" rpy="3.141592653589793 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-0.2" upper="0.2" effort="1e5" velocity="10"/>
  </joint>
  <transmission name="wheel_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wheel_slider"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
  </transmission>
  <gazebo reference="body"><material>Gazebo/Grey</material></gazebo>
  <roadrec:spring name="spring" body1="body" point1="0 0 0" body2="wheel" point2="0 0 0" stiffness_n_per_m="18000" free_length_m="0.5725"/>
  <roadrec:damper name="damper" body1="body" point1="0 0 0" body2="wheel" point2="0 0 0">
    <roadrec:point velocity_mps="-1" force_n="-1500"/>
    <roadrec:point velocity_mps="1" force_n="1500"/>
  </roadrec:damper>
  <roadrec:tire body="wheel" centre="0 0 0" stiffness_n_per_m="150000" unloaded_radius_m="0.33597" road_point="0 0 0"/>
  <roadrec:sensor name="body" link="imu_link" xyz="0 0 0"/>
  <roadrec:sensor name="wheel" link="wheel" xyz="0 0 0"/>
</robot>
