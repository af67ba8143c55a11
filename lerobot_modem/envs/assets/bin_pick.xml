<!-- Bin pick (MoDem-V2 FrankaBinPick): pick a 6" x 2" x 2" block from a bin and lift it 25 cm. -->
<mujoco model="bin_pick">
  <include file="robot.xml"/>  <!-- arm + end effector, from envs/mjcf.py -->
  <include file="scene_common.xml"/>
  <default>
    <default class="bin">
      <geom type="box" rgba="0.3 0.45 0.7 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="table" type="box" pos="0.5 0 0.412" size="0.35 0.6 0.412" rgba="0.55 0.45 0.35 1"/>
    <!-- floor top at z = 0.83 (block centre 0.855 at rest); walls 6 cm, below the hand at grasp height -->
    <body name="bin" pos="0.5 0 0.827">
      <geom name="bin_floor" class="bin" size="0.23 0.33 0.003"/>
      <geom name="bin_wall_front" class="bin" pos="0.23 0 0.03" size="0.008 0.33 0.03"/>
      <geom name="bin_wall_back" class="bin" pos="-0.23 0 0.03" size="0.008 0.33 0.03"/>
      <geom name="bin_wall_left" class="bin" pos="0 0.33 0.03" size="0.238 0.008 0.03"/>
      <geom name="bin_wall_right" class="bin" pos="0 -0.33 0.03" size="0.238 0.008 0.03"/>
    </body>
    <body name="object" pos="0.5 0 0.856">
      <freejoint name="object"/>
      <!-- 6" x 2" x 2" block (half-extents 0.0762 x 0.0254 x 0.0254 m), 0.1 kg (official obj0) -->
      <geom name="object" type="box" size="0.0762 0.0254 0.0254" mass="0.1" rgba="0.85 0.15 0.1 1"
            friction="1.2 0.01 0.001"/>
    </body>
    <site name="goal" pos="0.5 0 1.1" size="0.02" rgba="0 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
