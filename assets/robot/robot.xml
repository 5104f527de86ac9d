<!--
  graspexp robot: a 6R industrial arm of the Staubli RX60 / TX60 family, an F/T sensor between
  flange and gripper, and a PG70-class parallel gripper. Primitive geoms only. SI units.

  Kinematics (see assets/robot/README.md for the sources and why the long-arm variant):
    Staubli TX60L (long-arm successor of the RX60 the paper used), modified DH table
      shoulder height d1 = 0.375 m, shoulder offset d2 = 0.020 m (along the J2 axis),
      upper arm a2 = 0.400 m, forearm d4 = 0.450 m (J3 axis to wrist centre),
      wrist centre to flange d6 = 0.070 m; spherical wrist.
    joint limits (deg): J1 +-180, J2 +-127.5, J3 +-142.5, J4 +-270, J5 -122.5/+133.5, J6 +-270.
  Zero configuration: upper arm and forearm vertical, flange facing up (+z), J2/J3/J5 axes along
  +y, so a positive J2 leans the arm towards +x.

  Masses: arm links sum to ~35 kg of moving mass (TX60L arm: 52.5 kg with base); each geom carries
  its share so MuJoCo derives inertias from the primitive shapes.
  F/T sensor: ATI Mini45-class (45 mm diameter, ~16 mm tall, ~0.09 kg); the site `ft_site` is at
  the tool-side half, which belongs to body `gripper`, so the sensor measures the wrench that the
  flange exerts on everything below it (tool half, adapter, gripper, fingers, payload).
  Gripper: Schunk PG70-class: 35 mm stroke per jaw (70 mm maximum opening), ~1.4 kg, 200 N
  maximum gripping force (the actuator limit is set from configs/platform.yaml).
  TCP (`tcp`): midway between the finger pads, +z approach (out of the gripper), +y closing line.
  Finger joints: q = distance of the pad face from the TCP's y = 0 plane, so gap = q_left + q_right.
-->
<mujoco model="graspexp_robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="arm">
      <joint damping="2" armature="0.4"/>
      <geom contype="2" conaffinity="1" group="1" material="arm_white"/>
    </default>
    <default class="wrist">
      <joint damping="0.5" armature="0.05"/>
      <geom contype="2" conaffinity="1" group="1" material="arm_white"/>
    </default>
    <default class="tool">
      <geom contype="2" conaffinity="1" group="1" material="gripper_grey"/>
    </default>
    <default class="finger">
      <joint type="slide" damping="8" armature="0.02" range="0 0.035"/>
      <geom contype="2" conaffinity="1" group="1" material="gripper_grey"/>
    </default>
    <!-- priority 1: a pad's contact with an object takes the pad's own solref, solimp, friction
         and condim (the object geoms have priority 0). The floor-finger contacts are explicit
         pairs (graspexp/scene.py). -->
    <default class="pad">
      <geom type="box" contype="2" conaffinity="1" group="1" condim="4" friction="1.2 0.02 0.0001"
            material="pad_black" solref="0.004 1" solimp="0.9 0.97 0.001" priority="1"/>
    </default>
  </default>

  <asset>
    <material name="arm_white" rgba="0.92 0.92 0.90 1"/>
    <material name="arm_yellow" rgba="0.95 0.72 0.10 1"/>
    <material name="gripper_grey" rgba="0.45 0.47 0.50 1"/>
    <material name="sensor_blue" rgba="0.25 0.35 0.60 1"/>
    <material name="pad_black" rgba="0.08 0.08 0.08 1"/>
  </asset>

  <worldbody>
    <body name="base">
      <geom name="base_geom" type="cylinder" size="0.11 0.075" pos="0 0 0.075" mass="15"
            contype="2" conaffinity="1" group="1" material="arm_yellow"/>
      <body name="link1" gravcomp="1" childclass="arm">
        <joint name="joint1" axis="0 0 1" range="-3.14159 3.14159"/>
        <geom name="link1_column" type="cylinder" size="0.09 0.11" pos="0 0 0.26" mass="7"/>
        <geom name="link1_shoulder" type="cylinder" size="0.085 0.07" pos="0 0.03 0.375"
              quat="0.7071068 0.7071068 0 0" mass="4"/>
        <body name="link2" pos="0 0 0.375" gravcomp="1">
          <joint name="joint2" axis="0 1 0" range="-2.22529 2.22529"/>
          <geom name="link2_motor" type="cylinder" size="0.075 0.05" pos="0 0.15 0"
                quat="0.7071068 0.7071068 0 0" mass="2.5"/>
          <geom name="link2_arm" type="box" size="0.055 0.035 0.2" pos="0 0.145 0.2" mass="6"/>
          <body name="link3" pos="0 0.02 0.4" gravcomp="1">
            <joint name="joint3" axis="0 1 0" range="-2.48709 2.48709"/>
            <geom name="link3_elbow" type="cylinder" size="0.065 0.065" pos="0 0.06 0"
                  quat="0.7071068 0.7071068 0 0" mass="3.5"/>
            <geom name="link3_forearm" type="capsule" fromto="0 0 0.02 0 0 0.19" size="0.055" mass="2"/>
            <body name="link4" pos="0 0 0.2" gravcomp="1" childclass="wrist">
              <joint name="joint4" axis="0 0 1" range="-4.71239 4.71239"/>
              <geom name="link4_forearm" type="capsule" fromto="0 0 0.01 0 0 0.17" size="0.045" mass="2"/>
              <geom name="link4_fork" type="box" size="0.035 0.055 0.03" pos="0 0 0.2" mass="0.8"/>
              <body name="link5" pos="0 0 0.25" gravcomp="1">
                <joint name="joint5" axis="0 1 0" range="-2.13803 2.33001"/>
                <geom name="link5_wrist" type="cylinder" size="0.04 0.045" quat="0.7071068 0.7071068 0 0"
                      mass="1.0"/>
                <geom name="link5_neck" type="cylinder" size="0.032 0.015" pos="0 0 0.045" mass="0.3"/>
                <body name="link6" pos="0 0 0.07" gravcomp="1">
                  <joint name="joint6" axis="0 0 1" range="-4.71239 4.71239"/>
                  <site name="flange" size="0.005" rgba="1 0 0 0.5"/>
                  <geom name="link6_flange" type="cylinder" size="0.03 0.005" pos="0 0 -0.005" mass="0.15"/>
                  <geom name="ft_mount_half" type="cylinder" size="0.0225 0.004" pos="0 0 0.004" mass="0.045"
                        material="sensor_blue"/>
                  <body name="gripper" pos="0 0 0.008" childclass="tool">
                    <site name="ft_site" size="0.006" rgba="0 0 1 0.5"/>
                    <geom name="ft_tool_half" type="cylinder" size="0.0225 0.004" pos="0 0 0.004" mass="0.045"
                          material="sensor_blue"/>
                    <geom name="gripper_adapter" type="cylinder" size="0.035 0.005" pos="0 0 0.013" mass="0.10"/>
                    <geom name="gripper_housing" type="box" size="0.035 0.045 0.045" pos="0 0 0.063" mass="1.25"/>
                    <site name="tcp" pos="0 0 0.1705" size="0.004" rgba="0 1 0 0.5" group="4"/>
                    <body name="finger_left_body" pos="0 0 0.108">
                      <joint name="finger_left" class="finger" axis="0 1 0"/>
                      <geom name="finger_left_jaw" class="finger" type="box" size="0.015 0.011 0.007"
                            pos="0 0.014 0.007" mass="0.03"/>
                      <geom name="finger_left_plate" class="finger" type="box" size="0.011 0.004 0.036"
                            pos="0 0.007 0.0365" mass="0.025"/>
                      <geom name="finger_left_pad" class="pad" size="0.011 0.0015 0.01" pos="0 0.0015 0.0625"
                            mass="0.005"/>
                    </body>
                    <body name="finger_right_body" pos="0 0 0.108">
                      <joint name="finger_right" class="finger" axis="0 -1 0"/>
                      <geom name="finger_right_jaw" class="finger" type="box" size="0.015 0.011 0.007"
                            pos="0 -0.014 0.007" mass="0.03"/>
                      <geom name="finger_right_plate" class="finger" type="box" size="0.011 0.004 0.036"
                            pos="0 -0.007 0.0365" mass="0.025"/>
                      <geom name="finger_right_pad" class="pad" size="0.011 0.0015 0.01" pos="0 -0.0015 0.0625"
                            mass="0.005"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="finger_gap">
      <joint joint="finger_left" coef="1"/>
      <joint joint="finger_right" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <joint name="finger_coupling" joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0"
           solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="act_joint1" joint="joint1" kp="6000" kv="350" ctrlrange="-3.14159 3.14159" forcerange="-400 400"/>
    <position name="act_joint2" joint="joint2" kp="6000" kv="350" ctrlrange="-2.22529 2.22529" forcerange="-400 400"/>
    <position name="act_joint3" joint="joint3" kp="4000" kv="200" ctrlrange="-2.48709 2.48709" forcerange="-250 250"/>
    <position name="act_joint4" joint="joint4" kp="800" kv="30" ctrlrange="-4.71239 4.71239" forcerange="-60 60"/>
    <position name="act_joint5" joint="joint5" kp="800" kv="30" ctrlrange="-2.13803 2.33001" forcerange="-60 60"/>
    <position name="act_joint6" joint="joint6" kp="400" kv="12" ctrlrange="-4.71239 4.71239" forcerange="-30 30"/>
    <position name="act_gripper" tendon="finger_gap" kp="6000" kv="60" ctrlrange="0 0.07" forcerange="-100 100"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
    <accelerometer name="ft_accel" site="ft_site"/>
    <gyro name="ft_gyro" site="ft_site"/>
    <tendonpos name="finger_gap_sensor" tendon="finger_gap"/>
  </sensor>
</mujoco>
