<!--
  graspexp world: physics options, foam floor, lights and the stereo rig. The robot
  (assets/robot/robot.xml) and the object are attached by graspexp/scene.py with MjSpec, which
  also sets the floor contact, physics options and camera poses from configs/platform.yaml (the
  values here are the defaults, so this file shows the same world on its own).

  Foam floor: geom `floor`, top surface z = 0. The fingers' and the object's contacts with it
  are explicit pairs that graspexp/scene.py derives from the foam's compression curve
  (graspexp/foam.py, configs/platform.yaml floor.foam); the geom's own soft contact here (time
  constant 0.03 s, damping ratio 0.25) serves any other contact (an arm link).
  Cameras follow MuJoCo's convention: each looks along its -z axis, +x to the right of the
  image, +y up. The rig sits 0.8 m up and ~0.55 m in front of the drop area (x in [0.30, 0.60],
  y in [-0.25, 0.25]), tilted down towards its centre, with a 0.12 m baseline along camera x;
  a third camera, `stereo_top`, sits 0.10 m above the left one along camera y (an L-shaped
  trinocular rig: what one pair cannot triangulate, along its epipolar lines, the other pair
  can; graspexp/vision/rig.py).
-->
<mujoco model="graspexp_world">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <size memory="20M"/>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="150" elevation="-25"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
    <map znear="0.01" zfar="20"/>
  </visual>

  <asset>
    <texture name="foam" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.42 0.48 0.42" rgb2="0.36 0.42 0.37" mark="random" random="0.04"
             markrgb="0.55 0.60 0.55"/>
    <material name="foam" texture="foam" texrepeat="24 24" texuniform="false" reflectance="0"
              specular="0.05" shininess="0.05"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.8 -0.6 2.2" dir="-0.3 0.25 -1" diffuse="0.55 0.55 0.55"
           specular="0.1 0.1 0.1" castshadow="true"/>
    <light name="fill" pos="0.2 0.9 1.8" dir="0.1 -0.4 -1" diffuse="0.3 0.3 0.3"
           specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="2.5 2.5 0.05" material="foam" priority="1"
          friction="0.8 0.005 0.0001" solref="0.03 0.25" solimp="0.6 0.95 0.02"
          contype="1" conaffinity="1" condim="3" group="0"/>
    <camera name="stereo_left" mode="fixed" fovy="45" pos="1.0 -0.06 0.8"
            xyaxes="0 1 0 -0.82404192 0 0.56652882"/>
    <camera name="stereo_right" mode="fixed" fovy="45" pos="1.0 0.06 0.8"
            xyaxes="0 1 0 -0.82404192 0 0.56652882"/>
    <camera name="stereo_top" mode="fixed" fovy="45" pos="0.91759581 -0.06 0.85665288"
            xyaxes="0 1 0 -0.82404192 0 0.56652882"/>
    <camera name="overview" mode="fixed" fovy="50" pos="1.3 -1.1 1.1"
            xyaxes="0.65 0.76 0 -0.40 0.34 0.85"/>
  </worldbody>
</mujoco>
