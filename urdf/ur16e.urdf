<?xml version="1.0"?>
<!--
  Universal Robots UR16e, written from the public standard-DH parameters
  (d1=0.1807, a2=-0.4784, a3=-0.36, d4=0.17415, d5=0.11985, d6=0.11655 m;
  alpha = pi/2, 0, 0, pi/2, -pi/2, 0) and the data sheet (33 kg, reach 0.9 m,
  joint range +-2 pi, 120 deg/s base and shoulder, 180 deg/s elbow and wrists).

  Frames: link i (shoulder_link ... wrist_3_link) is the DH frame i-1 rotated
  by theta_i about its z axis; joint i+1 sits at the constant DH transform
  Tz(d_i) Tx(a_i) Rx(alpha_i) in link i. base_link is DH frame 0 (z up, the
  arm points along -x at q = 0); tool0 is DH frame 6 at the tool flange, so
  the chain composes exactly to the textbook DH forward kinematics.

  Collision: one capsule per link (7 in all), along the link-local z of its
  <origin>, sized to enclose the real housings (base flange 190 mm, shoulder
  and elbow housings about 160-180 mm, upper-arm tube, forearm tube about
  95 mm, wrists about 90 mm, plus 1-2 cm margin). Lateral offsets of the real
  arm along the joint axes: upper arm 0.176 m, forearm 0.039 m (the DH d4 is
  their net offset up to the wrist). Visual: plain cylinders, no <material>
  (SAPIEN builds a render material for one and then needs a GPU). Inertials:
  solid cylinders along the capsules, 33.5 kg in total.
-->
<robot name="ur16e">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.024041666666666666" ixy="0" ixz="0" iyy="0.024041666666666666" iyz="0" izz="0.0225625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.095" length="0.08"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><capsule radius="0.095" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 -0.03 0.1807" rpy="1.5707963267948966 0 0"/>
      <mass value="7.8"/>
      <inertia ixx="0.03042" ixy="0" ixz="0" iyy="0.03042" iyz="0" izz="0.03159"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.03 0.1807" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.09" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.03 0.1807" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.09" length="0.06"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2392 0 0.176" rpy="0 1.5707963267948966 0"/>
      <mass value="10.9"/>
      <inertia ixx="0.30066792533333336" ixy="0" ixz="0" iyy="0.30066792533333336" iyz="0" izz="0.03488"/>
    </inertial>
    <visual>
      <origin xyz="-0.2392 0 0.176" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.08" length="0.4784"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.2392 0 0.176" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.08" length="0.4784"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.18 0 0.039" rpy="0 1.5707963267948966 0"/>
      <mass value="4.6"/>
      <inertia ixx="0.07409833333333331" ixy="0" ixz="0" iyy="0.07409833333333331" iyz="0" izz="0.0097175"/>
    </inertial>
    <visual>
      <origin xyz="-0.18 0 0.039" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.065" length="0.36"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.18 0 0.039" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.065" length="0.36"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="0.005005" ixy="0" ixz="0" iyy="0.005005" iyz="0" izz="0.0033275"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.08"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="2.1"/>
      <inertia ixx="0.0043225" ixy="0" ixz="0" iyy="0.0043225" iyz="0" izz="0.00317625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.07"/></geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="0.0018525" ixy="0" ixz="0" iyy="0.0018525" iyz="0" izz="0.00136125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.07"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.07"/></geometry>
    </collision>
  </link>
  <link name="tool0"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330" velocity="2.0943951023931953"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1807" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330" velocity="2.0943951023931953"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.4784 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.36 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.141592653589793"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.17415" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.141592653589793"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.11985" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.141592653589793"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="flange_tool0_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.11655" rpy="0 0 0"/>
  </joint>
</robot>
