<!--
  P2-style simple hand (Rodriguez, Mason et al., "Abort and Retry in Grasping", Sec. I).

  Four thin cylindrical fingers arranged symmetrically around a low-friction circular
  palm, all compliantly coupled to ONE motor: each finger is pulled toward the motor
  angle by a fixed tendon  L = q_motor - q_finger  with stiffness, so a blocked finger
  stops while the motor keeps going ("close the hand and let the fingers fall where
  they may").  Motor and finger joints carry absolute encoders (jointpos sensors).

  The hand rides on a stiff position-controlled 4-DOF arm (x, y, z, yaw) that blindly
  follows a preprogrammed path.  Units: metres, kilograms, seconds, radians.
  Palm frame: site "palm", origin at the centre of the palm face, +z out of the palm
  (towards the fingertips), x/y in the palm plane.
-->
<mujoco model="p2_hand">
  <compiler angle="radian" autolimits="true"/>
  <!-- stiff servos and light links: implicit damping keeps the hand stable on its own -->
  <option timestep="0.005" integrator="implicitfast"/>

  <default>
    <default class="p2">
      <joint damping="0.01" armature="0.0005"/>
      <default class="p2_finger">
        <!-- thin cylindrical finger: 4 mm radius, 100 mm long -->
        <geom type="capsule" size="0.004" friction="0.25 0.005 0.0001" rgba="0.15 0.15 0.17 1"
              contype="1" conaffinity="1" condim="3" solref="0.004 1"/>
        <joint type="hinge" range="-0.1 1.57" damping="0.004" armature="0.0002"/>
      </default>
      <default class="p2_palm">
        <!-- low-friction palm -->
        <geom type="cylinder" friction="0.15 0.005 0.0001" rgba="0.55 0.56 0.6 1"
              contype="1" conaffinity="1" condim="3"/>
      </default>
      <default class="p2_arm">
        <joint type="slide" damping="0" armature="0.0"/>
        <position kp="3000" kv="120"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- wrist frame starts above the bin; arm joints move it along the preprogrammed path -->
    <body name="hand" pos="0 0 0.30" childclass="p2" gravcomp="1">
      <joint name="arm_x" class="p2_arm" axis="1 0 0" range="-0.5 0.8"/>
      <joint name="arm_y" class="p2_arm" axis="0 1 0" range="-0.5 0.5"/>
      <joint name="arm_z" class="p2_arm" axis="0 0 1" range="-0.3 0.3"/>
      <joint name="arm_yaw" type="hinge" axis="0 0 1" range="-3.2 3.2" damping="0"/>
      <inertial pos="0 0 0.02" mass="0.6" diaginertia="0.001 0.001 0.001"/>
      <geom name="wrist" type="cylinder" size="0.02 0.03" pos="0 0 0.036" rgba="0.3 0.3 0.33 1"
            contype="0" conaffinity="0"/>
      <!-- palm: 45 mm radius disc, face at z = -0.006 -->
      <geom name="palm" class="p2_palm" size="0.045 0.006"/>
      <site name="palm" pos="0 0 -0.006" quat="0 1 0 0" size="0.004" rgba="1 0 0 0"/>

      <!-- the single motor: an internal hinge, position-servoed -->
      <body name="motor" gravcomp="1">
        <joint name="motor" type="hinge" axis="0 0 1" range="-0.1 2.0" damping="0.05"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-4 1e-4 1e-4"/>
      </body>

      <!-- fingers at 45 + 90k degrees; hinge axis is the tangent (-sin, cos, 0), so a
           positive angle swings the tip towards the palm centre.  Each finger is set
           8 mm off its radial line so the four interleave when fully closed. -->
      <body name="finger_0" pos="0.0240 0.0353 -0.006" gravcomp="1">
        <joint name="finger_0" class="p2_finger" axis="-0.7071 0.7071 0"/>
        <geom name="finger_0" class="p2_finger" fromto="0 0 0 0 0 -0.10" mass="0.01"/>
      </body>
      <body name="finger_1" pos="-0.0353 0.0240 -0.006" gravcomp="1">
        <joint name="finger_1" class="p2_finger" axis="-0.7071 -0.7071 0"/>
        <geom name="finger_1" class="p2_finger" fromto="0 0 0 0 0 -0.10" mass="0.01"/>
      </body>
      <body name="finger_2" pos="-0.0240 -0.0353 -0.006" gravcomp="1">
        <joint name="finger_2" class="p2_finger" axis="0.7071 -0.7071 0"/>
        <geom name="finger_2" class="p2_finger" fromto="0 0 0 0 0 -0.10" mass="0.01"/>
      </body>
      <body name="finger_3" pos="0.0353 -0.0240 -0.006" gravcomp="1">
        <joint name="finger_3" class="p2_finger" axis="0.7071 0.7071 0"/>
        <geom name="finger_3" class="p2_finger" fromto="0 0 0 0 0 -0.10" mass="0.01"/>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- fingers interleave and never touch each other or the palm -->
    <exclude body1="finger_0" body2="finger_1"/>
    <exclude body1="finger_0" body2="finger_2"/>
    <exclude body1="finger_0" body2="finger_3"/>
    <exclude body1="finger_1" body2="finger_2"/>
    <exclude body1="finger_1" body2="finger_3"/>
    <exclude body1="finger_2" body2="finger_3"/>
  </contact>

  <tendon>
    <!-- compliant coupling: spring on L = q_motor - q_finger (N m / rad) -->
    <fixed name="couple_0" stiffness="0.6" springlength="0"><joint joint="motor" coef="1"/><joint joint="finger_0" coef="-1"/></fixed>
    <fixed name="couple_1" stiffness="0.6" springlength="0"><joint joint="motor" coef="1"/><joint joint="finger_1" coef="-1"/></fixed>
    <fixed name="couple_2" stiffness="0.6" springlength="0"><joint joint="motor" coef="1"/><joint joint="finger_2" coef="-1"/></fixed>
    <fixed name="couple_3" stiffness="0.6" springlength="0"><joint joint="motor" coef="1"/><joint joint="finger_3" coef="-1"/></fixed>
  </tendon>

  <actuator>
    <position name="arm_x" joint="arm_x" class="p2_arm"/>
    <position name="arm_y" joint="arm_y" class="p2_arm"/>
    <position name="arm_z" joint="arm_z" class="p2_arm"/>
    <position name="arm_yaw" joint="arm_yaw" kp="30" kv="2"/>
    <!-- the hand's one motor -->
    <position name="motor" joint="motor" kp="8" kv="0.3" forcerange="-3 3"/>
  </actuator>

  <sensor>
    <!-- absolute encoders: the grasp signature -->
    <jointpos name="enc_motor" joint="motor"/>
    <jointpos name="enc_finger_0" joint="finger_0"/>
    <jointpos name="enc_finger_1" joint="finger_1"/>
    <jointpos name="enc_finger_2" joint="finger_2"/>
    <jointpos name="enc_finger_3" joint="finger_3"/>
  </sensor>
</mujoco>
