<!--
  Incline push (MoDem-V2 FrankaBinPush): a bin tilted 0.4 rad about x; a capsule rests at its low
  end, held by an invisible tether (limited spatial tendon, 0-0.4 m, official) to the goal at the
  top wall. Push it up and keep it there. Geometry in the bin frame: floor top at local z = 0,
  capsule centre at local z = 0.03, goal against the top wall at local y = -0.22. The bin pose puts
  that goal at the official (0.5, -0.22, 1.085).
-->
<mujoco model="incline_push">
  <include file="robot.xml"/>  <!-- arm + end effector, from envs/mjcf.py -->
  <include file="scene_common.xml"/>
  <worldbody>
    <geom name="table" type="box" pos="0.5 0 0.412" size="0.35 0.6 0.412" rgba="0.55 0.45 0.35 1"/>
    <body name="incline" pos="0.5 -0.0291 0.9719" euler="-0.4 0 0">
      <!-- a trough 1.5 cm wider than the capsule on each side: it guides the rolling capsule. The
           palm nearly fills its width, so the side walls (3.5 cm, above the capsule's centre) must
           stay below the palm even with the fingertips on the floor; 6 cm walls cleared the palm
           by 2 mm at the scripted push height and turned every small height error into a
           250-350 N wall contact -->
      <geom name="incline_floor" type="box" pos="0 0.03 -0.01" size="0.125 0.29 0.01" rgba="0.3 0.45 0.7 1"/>
      <geom name="incline_wall_left" type="box" pos="-0.115 0.03 0.0175" size="0.01 0.29 0.0175" rgba="0.3 0.45 0.7 1"/>
      <geom name="incline_wall_right" type="box" pos="0.115 0.03 0.0175" size="0.01 0.29 0.0175" rgba="0.3 0.45 0.7 1"/>
      <geom name="incline_wall_top" type="box" pos="0 -0.26 0.03" size="0.125 0.01 0.03" rgba="0.3 0.45 0.7 1"/>
      <geom name="incline_wall_low" type="box" pos="0 0.33 0.03" size="0.125 0.01 0.03" rgba="0.3 0.45 0.7 1"/>
      <!-- a wedge under the bin, for the picture only (no collisions) -->
      <geom type="box" pos="0 0.03 -0.09" size="0.12 0.27 0.07" contype="0" conaffinity="0" rgba="0.4 0.4 0.42 1"/>
      <site name="goal" pos="0 -0.22 0.03" size="0.02" rgba="0 1 0 0.3" group="4"/>
    </body>
    <body name="object" pos="0.5 0.15 0.95" euler="0 1.5708 0">
      <freejoint name="object"/>
      <!-- capsule r = 3 cm, half-length 6 cm, 0.1 kg (official); axis along world x: it rolls -->
      <!-- priority: its own, lower friction applies against the rubber fingertips too, so the
           fingers can slide over the rolling surface instead of wedging it against the floor -->
      <geom name="object" type="capsule" size="0.03 0.06" mass="0.1" rgba="0.9 0.75 0.1 1"
            priority="1" friction="0.4 0.005 0.0001"/>
      <site name="object_center" size="0.005" group="4"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="tether" limited="true" range="0 0.4" rgba="0 0 0 0" group="4">
      <site site="object_center"/>
      <site site="goal"/>
    </spatial>
  </tendon>
</mujoco>
