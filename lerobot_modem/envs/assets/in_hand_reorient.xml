<!--
  In-hand reorient (MoDem-V2 FrankaBinReorient): a bottle lies on its side in a bin; stand it upright
  (cap up) and finish with the hand open-ish and lifted clear. Bottle in its own frame: z from the
  flat bottom (z = -0.05) through the body (r 3.5 cm) and neck (r 1.5 cm) to the red cap.
-->
<mujoco model="in_hand_reorient">
  <include file="robot.xml"/>  <!-- arm + end effector, from envs/mjcf.py -->
  <include file="scene_common.xml"/>
  <default>
    <default class="bin">
      <geom type="box" rgba="0.3 0.45 0.7 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="table" type="box" pos="0.5 0 0.412" size="0.35 0.6 0.412" rgba="0.55 0.45 0.35 1"/>
    <body name="bin" pos="0.5 0 0.827">
      <geom name="bin_floor" class="bin" size="0.23 0.33 0.003"/>
      <geom name="bin_wall_front" class="bin" pos="0.23 0 0.03" size="0.008 0.33 0.03"/>
      <geom name="bin_wall_back" class="bin" pos="-0.23 0 0.03" size="0.008 0.33 0.03"/>
      <geom name="bin_wall_left" class="bin" pos="0 0.33 0.03" size="0.238 0.008 0.03"/>
      <geom name="bin_wall_right" class="bin" pos="0 -0.33 0.03" size="0.238 0.008 0.03"/>
    </body>
    <body name="object" pos="0.5 0 0.87">
      <freejoint name="object"/>
      <geom name="bottle_body" type="cylinder" size="0.035 0.05" mass="0.08" rgba="0.2 0.6 0.85 1"/>
      <geom name="bottle_neck" type="cylinder" size="0.015 0.035" pos="0 0 0.085" mass="0.015" rgba="0.2 0.6 0.85 1"/>
      <!-- the cap is no wider than the neck, so it slips past the pinching fingertips as the bottle
           swings upright about them -->
      <geom name="bottle_cap" type="cylinder" size="0.014 0.006" pos="0 0 0.126" mass="0.005" rgba="0.9 0.1 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
