<?xml version="1.0"?>
<!-- A parallel-jaw gripper with the published dimensions of the Franka Emika Hand
     (SOURCE.md): two fingers on one prismatic drive, the right a mimic of the left,
     0..40 mm each (80 mm stroke), 70 N continuous grasping force per jaw. Collision
     geometry is boxes: the hand body, and per finger its body and its 18 x 22 mm pad.
     The palm frame is the hand's flange; the fingers close along y, the approach is +z.
     Written for graspmap; not a copy of franka_description. -->
<robot name="franka_hand_like">
  <link name="hand">
    <collision>
      <origin xyz="0 0 0.0292"/>
      <geometry><box size="0.063 0.204 0.0584"/></geometry>
    </collision>
  </link>
  <link name="left_finger">
    <collision>
      <origin xyz="0 0.013 0.016"/>
      <geometry><box size="0.018 0.014 0.032"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.0045 0.043"/>
      <geometry><box size="0.018 0.009 0.022"/></geometry>
    </collision>
  </link>
  <link name="right_finger">
    <collision>
      <origin xyz="0 -0.013 0.016"/>
      <geometry><box size="0.018 0.014 0.032"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.0045 0.043"/>
      <geometry><box size="0.018 0.009 0.022"/></geometry>
    </collision>
  </link>
  <!-- q = 0: the pads meet at y = 0; q = 0.04: each pad 40 mm from the middle. effort is
       the drive's generalised force on the coupled pair: 140 N gives 70 N on each jaw. -->
  <joint name="finger_joint1" type="prismatic">
    <parent link="hand"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0.0584"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="140" velocity="0.05"/>
  </joint>
  <joint name="finger_joint2" type="prismatic">
    <parent link="hand"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0.0584"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="140" velocity="0.05"/>
    <mimic joint="finger_joint1" multiplier="1" offset="0"/>
  </joint>
</robot>
