<!--
  Post-grasp task stations ("A Data-Driven Statistical Framework for Post-Grasp
  Manipulation", Sec. I and III): a table to stand a marker upright on (placing), a plate
  with a square hole to drop it through (dropping), and a close-fitting blind bore to
  insert it into (insertion).  One free marker is released over one station per trial by
  recorder/tasks.py, which also rewrites the parametrised geoms (table height, hole width,
  bore clearance and lip radius) from TaskParams; the numbers below are the defaults.

  The task marker is a flat-ended CYLINDER, 18 mm diameter, 120 mm long, 15 g: the same
  envelope and mass as the bin marker (capsule r 9 mm, half-length 51 mm), but with flat
  ends, because a capsule's hemispherical end cannot stand upright.  Both ends are alike,
  matching the axis angle's period of pi.

  Units: metres, kilograms, seconds, radians.
-->
<mujoco model="p2_post_grasp_tasks">
  <compiler angle="radian" autolimits="true"/>

  <!-- 1 ms steps: the marker falls up to ~1.5 m/s past 1.5 mm clearances.  multiccd gives a
       flat end standing on a box several contact points, so it can stand still. -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" iterations="50"
          ls_iterations="20">
    <flag multiccd="enable"/>
  </option>
  <statistic center="0 0 0.1" extent="0.8"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.4 0.4 0.4" specular="0.05 0.05 0.05"/>
  </visual>

  <asset>
    <material name="floor" rgba="0.6 0.6 0.6 1"/>
    <material name="table" rgba="0.55 0.42 0.3 1"/>
    <material name="plate" rgba="0.35 0.4 0.5 1"/>
    <material name="fixture" rgba="0.5 0.5 0.55 1"/>
    <material name="marker" rgba="0.95 0.88 0.08 1"/>
  </asset>

  <default>
    <default class="task_marker">
      <!-- same friction as the bin marker class in scene.xml -->
      <geom type="cylinder" size="0.009 0.060" mass="0.015" friction="0.25 0.005 0.0001"
            material="marker" condim="3" contype="1" conaffinity="1"/>
    </default>
    <default class="station">
      <geom type="box" friction="0.5 0.005 0.0001" condim="3" contype="1" conaffinity="1"/>
      <default class="fixture">
        <!-- stiff contacts: the insertion push presses the light marker with ~1 N, which
             the default (gravity-scale) contact softness would let sink millimetres in -->
        <geom material="fixture" solref="0.002 1" solimp="0.95 0.99 0.0005"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7"
           castshadow="false"/>
    <geom name="floor" type="plane" size="1 1 0.01" material="floor" friction="0.5 0.005 0.0001"/>

    <!-- placing: a 400 x 400 mm table, top 100 mm above the floor -->
    <body name="table" pos="0 0 0">
      <geom name="table_top" class="station" material="table" size="0.2 0.2 0.05" pos="0 0 0.05"/>
      <site name="place_target" pos="0 0 0.1" size="0.003" rgba="1 0 0 1" group="3"/>
    </body>

    <!-- dropping: a 300 x 300 x 6 mm plate, top 200 mm above the floor, with a 40 x 40 mm
         square hole in the middle (four strips around the opening; legs omitted) -->
    <body name="drop_plate" pos="0.5 0 0">
      <geom name="plate_px" class="station" material="plate" size="0.065 0.15 0.003"
            pos="0.085 0 0.197"/>
      <geom name="plate_nx" class="station" material="plate" size="0.065 0.15 0.003"
            pos="-0.085 0 0.197"/>
      <geom name="plate_py" class="station" material="plate" size="0.02 0.065 0.003"
            pos="0 0.085 0.197"/>
      <geom name="plate_ny" class="station" material="plate" size="0.02 0.065 0.003"
            pos="0 -0.085 0.197"/>
      <site name="drop_target" pos="0 0 0.2" size="0.003" rgba="1 0 0 1" group="3"/>
    </body>

    <!-- insertion: a blind octagonal bore on the floor, 50 mm deep, inscribed radius
         10.5 mm (1.5 mm radial clearance on the flats, 2.4 mm in the corners).  Eight
         10 mm walls (box x = radial, y = tangential), a rounded lip of eight 5 mm capsules
         along the top edges (it guides the marker in like a chamfer), and a floor. -->
    <body name="insert_fixture" pos="-0.5 0 0">
      <geom name="bore_floor" class="fixture" size="0.03 0.03 0.005" pos="0 0 0.005"/>
      <geom name="bore_wall_0" class="fixture" size="0.005 0.00849 0.025" pos="0.01550 0.00000 0.035" euler="0 0 0.000000"/>
      <geom name="bore_wall_1" class="fixture" size="0.005 0.00849 0.025" pos="0.01096 0.01096 0.035" euler="0 0 0.785398"/>
      <geom name="bore_wall_2" class="fixture" size="0.005 0.00849 0.025" pos="0.00000 0.01550 0.035" euler="0 0 1.570796"/>
      <geom name="bore_wall_3" class="fixture" size="0.005 0.00849 0.025" pos="-0.01096 0.01096 0.035" euler="0 0 2.356194"/>
      <geom name="bore_wall_4" class="fixture" size="0.005 0.00849 0.025" pos="-0.01550 0.00000 0.035" euler="0 0 3.141593"/>
      <geom name="bore_wall_5" class="fixture" size="0.005 0.00849 0.025" pos="-0.01096 -0.01096 0.035" euler="0 0 3.926991"/>
      <geom name="bore_wall_6" class="fixture" size="0.005 0.00849 0.025" pos="0.00000 -0.01550 0.035" euler="0 0 4.712389"/>
      <geom name="bore_wall_7" class="fixture" size="0.005 0.00849 0.025" pos="0.01096 -0.01096 0.035" euler="0 0 5.497787"/>
      <geom name="bore_lip_0" class="fixture" type="capsule" size="0.005" fromto="0.01550 -0.00642 0.06 0.01550 0.00642 0.06"/>
      <geom name="bore_lip_1" class="fixture" type="capsule" size="0.005" fromto="0.01550 0.00642 0.06 0.00642 0.01550 0.06"/>
      <geom name="bore_lip_2" class="fixture" type="capsule" size="0.005" fromto="0.00642 0.01550 0.06 -0.00642 0.01550 0.06"/>
      <geom name="bore_lip_3" class="fixture" type="capsule" size="0.005" fromto="-0.00642 0.01550 0.06 -0.01550 0.00642 0.06"/>
      <geom name="bore_lip_4" class="fixture" type="capsule" size="0.005" fromto="-0.01550 0.00642 0.06 -0.01550 -0.00642 0.06"/>
      <geom name="bore_lip_5" class="fixture" type="capsule" size="0.005" fromto="-0.01550 -0.00642 0.06 -0.00642 -0.01550 0.06"/>
      <geom name="bore_lip_6" class="fixture" type="capsule" size="0.005" fromto="-0.00642 -0.01550 0.06 0.00642 -0.01550 0.06"/>
      <geom name="bore_lip_7" class="fixture" type="capsule" size="0.005" fromto="0.00642 -0.01550 0.06 0.01550 -0.00642 0.06"/>
      <!-- top of the walls; the lip rises 5 mm above it -->
      <site name="insert_target" pos="0 0 0.06" size="0.003" rgba="1 0 0 1" group="3"/>
    </body>

    <!-- the gripper for insertion: a kinematic (mocap) frame that holds the marker through
         the compliant "grip" weld while it pushes the marker into the bore -->
    <body name="gripper" mocap="true" pos="0 0.5 0.05"/>

    <!-- the marker, parked beside the stations until a trial places it -->
    <body name="marker" pos="0 0.5 0.05">
      <freejoint name="marker"/>
      <geom name="marker" class="task_marker"/>
    </body>
  </worldbody>

  <equality>
    <!-- compliant grip (wrist compliance): keeps the marker at the gripper frame; soft, so
         the bore lip can steer the marker by a few millimetres.  Off until a trial
         turns it on. -->
    <weld name="grip" body1="marker" body2="gripper" relpose="0 0 0 1 0 0 0" active="false"
          solref="0.01 1"/>
  </equality>
</mujoco>
