<!-- Planar push (MoDem-V2 FrankaPlanarPush): push a block across the table to a fixed goal. -->
<mujoco model="planar_push">
  <include file="robot.xml"/>  <!-- arm + end effector, from envs/mjcf.py -->
  <include file="scene_common.xml"/>
  <worldbody>
    <geom name="table" type="box" pos="0.5 0 0.412" size="0.35 0.6 0.412" rgba="0.55 0.45 0.35 1"/>
    <body name="object" pos="0.48 0.28 0.85">
      <freejoint name="object"/>
      <!-- 12 x 4 x 4.2 cm block, 0.1 kg (official obj0) -->
      <geom name="object" type="box" size="0.06 0.02 0.021" mass="0.1" rgba="0.85 0.15 0.1 1"/>
    </body>
    <!-- the goal is not drawn: the pixel agent must infer it, as in the official env -->
    <site name="goal" pos="0.48 -0.1 0.845" size="0.02" rgba="0 1 0 0.3" group="4"/>
  </worldbody>
</mujoco>
