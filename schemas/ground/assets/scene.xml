<!--
  Bin-picking scene: the P2 hand above a bin of identical highlighter-sized markers,
  and a palm camera beside the bin that looks up at the hand after the lift
  ("Abort and Retry in Grasping", Fig. 1a and Sec. VI-B).

  Markers are added in code (recorder/scene.py) with class "marker", because their number
  is a scene parameter.  Units: metres, kilograms, seconds, radians.
-->
<mujoco model="p2_bin_picking">
  <compiler angle="radian" autolimits="true"/>
  <include file="p2_hand.xml"/>

  <option timestep="0.005" integrator="implicitfast" cone="pyramidal" iterations="30"
          ls_iterations="10"/>
  <size memory="20M"/>
  <statistic center="0.15 0 0.15" extent="0.5"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0.05 0.05 0.05"/>
  </visual>

  <asset>
    <texture name="backdrop" type="2d" builtin="checker" rgb1="0.42 0.40 0.37"
             rgb2="0.36 0.35 0.33" width="64" height="64" mark="random" random="0.05"
             markrgb="0.5 0.5 0.5"/>
    <material name="backdrop" texture="backdrop" texrepeat="6 6"/>
    <material name="bin" rgba="0.25 0.32 0.45 1"/>
    <material name="floor" rgba="0.6 0.6 0.6 1"/>
  </asset>

  <default>
    <default class="marker">
      <!-- highlighter: 18 mm diameter, 120 mm long, 15 g.  Capsules collide much
           faster than cylinders. -->
      <geom type="capsule" size="0.009 0.051" mass="0.015" friction="0.25 0.005 0.0001"
            rgba="0.95 0.88 0.08 1" condim="3" contype="1" conaffinity="1"/>
    </default>
    <default class="bin">
      <geom type="box" material="bin" friction="0.4 0.005 0.0001" contype="1" conaffinity="1"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.35 0.2 0.0" dir="0 -0.3 1" directional="true"
           diffuse="0.7 0.7 0.7" specular="0.1 0.1 0.1" castshadow="false"/>
    <light name="top" pos="0 0 1.2" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5"
           castshadow="false"/>
    <geom name="floor" type="plane" size="1 1 0.01" material="floor" contype="1" conaffinity="1"/>

    <!-- bin: 200 x 200 mm inside, 120 mm walls -->
    <body name="bin" pos="0 0 0">
      <geom name="bin_floor" class="bin" size="0.11 0.11 0.005" pos="0 0 0.005"/>
      <geom name="bin_wall_px" class="bin" size="0.005 0.11 0.06" pos="0.105 0 0.07"/>
      <geom name="bin_wall_nx" class="bin" size="0.005 0.11 0.06" pos="-0.105 0 0.07"/>
      <geom name="bin_wall_py" class="bin" size="0.11 0.005 0.06" pos="0 0.105 0.07"/>
      <geom name="bin_wall_ny" class="bin" size="0.11 0.005 0.06" pos="0 -0.105 0.07"/>
    </body>

    <!-- palm camera station: the hand is presented 0.38 m to the side, palm down, over a
         camera looking straight up; a textured ceiling backdrop closes the view. -->
    <camera name="palm_camera" pos="0.38 0 0.10" xyaxes="0 -1 0 -1 0 0" fovy="50"/>
    <geom name="backdrop" type="box" size="0.4 0.4 0.002" pos="0.38 0 0.75" material="backdrop"
          contype="0" conaffinity="0" group="1"/>
  </worldbody>
</mujoco>
