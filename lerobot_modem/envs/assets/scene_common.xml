<!-- Floor, light, and the fixed cameras shared by every task
     (official positions, docs/official_code.md#simulated-tasks). -->
<mujoco model="scene_common">
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="128" height="128" rgb1=".25 .3 .35" rgb2=".15 .2 .25"/>
    <material name="grid" texture="grid" texrepeat="6 6"/>
  </asset>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="grid"/>
    <body name="robot_stand" pos="0 0 0.41">
      <geom type="box" size="0.12 0.12 0.41" rgba="0.3 0.3 0.32 1"/>
    </body>
    <!-- cameras aim at a fixed point over the workspace -->
    <body name="camera_target" pos="0.5 0 0.85"/>
    <camera name="left" pos="0.16 0.68 1.35" mode="targetbody" target="camera_target"/>
    <camera name="right" pos="0.78 -0.68 1.35" mode="targetbody" target="camera_target"/>
    <camera name="top" pos="0.5 0 2.2" mode="targetbody" target="camera_target"/>
  </worldbody>
</mujoco>
