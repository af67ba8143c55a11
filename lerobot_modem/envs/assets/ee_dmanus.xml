<!--
  A D'Manus-like three-finger hand (10 DoF) from primitive geoms, grafted onto the arm's link7 by
  lerobot_modem.envs.mjcf (by hand: no hand on PyPI matches; docs/tasks.md#rendering). Thumb:
  abduction + 3 flexions; index and pinky: abduction + 2 flexions. Index and pinky
  sit on the +y edge of the palm, the thumb on the -y edge opposite the index, so they close towards each other along
  the hand's y axis, like the parallel gripper. Joint ranges after the D'Manus hardware map
  (abduction [-0.75, 0.57], MCP [-0.2, 2.14], PIP/DIP [0, 2.0]); Dynamixel-like servos (a few N m).
  Fingertips are balls slightly wider than the phalanges, so a thumb-index pinch touches at two
  points only and the pinched object can pivot about the line between them (torsional friction is
  small): this is how the scripted expert lets a bottle swing upright.
-->
<mujoco model="ee_dmanus">
  <default>
    <default class="dmanus">
      <joint type="hinge" armature="0.002" damping="0.05"/>
      <geom type="capsule" size="0.009" rgba="0.25 0.25 0.28 1" friction="1.2 0.0001 0.0001" condim="3"
            density="600"/>
      <general biastype="affine" gainprm="4" biasprm="0 -4 -0.15" forcerange="-2.5 2.5"/>
      <!-- stiffer abduction: pinch friction must not push the fingertips sideways -->
      <default class="abduction">
        <joint axis="0 1 0" range="-0.75 0.57"/>
        <general ctrlrange="-0.75 0.57" gainprm="12" biasprm="0 -12 -0.3"/>
      </default>
      <default class="flexion">
        <joint axis="1 0 0" range="0 2.0"/>
        <general ctrlrange="0 2.0"/>
      </default>
      <default class="mcp">
        <joint axis="1 0 0" range="-0.2 2.14"/>
        <general ctrlrange="-0.2 2.14"/>
      </default>
      <!-- the thumb faces the other fingers: its flexion axes point the other way -->
      <default class="thumb_flexion">
        <joint axis="-1 0 0" range="0 2.0"/>
        <general ctrlrange="0 2.0"/>
      </default>
      <default class="thumb_mcp">
        <joint axis="-1 0 0" range="-0.2 2.14"/>
        <general ctrlrange="-0.2 2.14"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834" gravcomp="1" childclass="dmanus">
      <geom name="palm" type="box" size="0.05 0.05 0.015" pos="0 0 0.015" rgba="0.85 0.85 0.85 1" density="300"/>
      <camera name="wrist" pos="0.06 0 0.0" xyaxes="0 1 0 1 0 0" fovy="75"/>
      <!-- TCP between the fingertips of the straight fingers -->
      <site name="tcp" pos="0 0 0.11" size="0.005" group="4"/>
      <body name="ff_proximal" pos="0.028 0.035 0.03" gravcomp="1">
        <joint name="ff_adb" class="abduction"/>
        <joint name="ff_mcp" class="mcp"/>
        <geom fromto="0 0 0 0 0 0.05"/>
        <body name="ff_distal" pos="0 0 0.05" gravcomp="1">
          <joint name="ff_pip" class="flexion"/>
          <geom fromto="0 0 0 0 0 0.04"/>
          <geom name="ff_tip" type="sphere" size="0.014" pos="0 0 0.04"/>
        </body>
      </body>
      <body name="pf_proximal" pos="-0.028 0.035 0.03" gravcomp="1">
        <joint name="pf_adb" class="abduction"/>
        <joint name="pf_mcp" class="mcp"/>
        <geom fromto="0 0 0 0 0 0.05"/>
        <body name="pf_distal" pos="0 0 0.05" gravcomp="1">
          <joint name="pf_pip" class="flexion"/>
          <geom fromto="0 0 0 0 0 0.04"/>
          <geom name="pf_tip" type="sphere" size="0.014" pos="0 0 0.04"/>
        </body>
      </body>
      <!-- the thumb faces the index finger squarely, so a thumb-index pinch has collinear contacts:
           the pinched object can pivot about that line instead of being twisted by the grasp -->
      <body name="tf_proximal" pos="0.028 -0.035 0.03" gravcomp="1">
        <joint name="tf_adb" class="abduction"/>
        <joint name="tf_mcp" class="thumb_mcp"/>
        <geom fromto="0 0 0 0 0 0.035"/>
        <body name="tf_middle" pos="0 0 0.035" gravcomp="1">
          <joint name="tf_pip" class="thumb_flexion"/>
          <geom fromto="0 0 0 0 0 0.03"/>
          <body name="tf_distal" pos="0 0 0.03" gravcomp="1">
            <joint name="tf_dip" class="thumb_flexion"/>
            <geom fromto="0 0 0 0 0 0.025"/>
            <geom name="tf_tip" type="sphere" size="0.014" pos="0 0 0.025"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="link7" body2="hand"/>
    <exclude body1="link6" body2="hand"/>
  </contact>
  <actuator>
    <general class="abduction" name="act_tf_adb" joint="tf_adb"/>
    <general class="thumb_mcp" name="act_tf_mcp" joint="tf_mcp"/>
    <general class="thumb_flexion" name="act_tf_pip" joint="tf_pip"/>
    <general class="thumb_flexion" name="act_tf_dip" joint="tf_dip"/>
    <general class="abduction" name="act_ff_adb" joint="ff_adb"/>
    <general class="mcp" name="act_ff_mcp" joint="ff_mcp"/>
    <general class="flexion" name="act_ff_pip" joint="ff_pip"/>
    <general class="abduction" name="act_pf_adb" joint="pf_adb"/>
    <general class="mcp" name="act_pf_mcp" joint="pf_mcp"/>
    <general class="flexion" name="act_pf_pip" joint="pf_pip"/>
  </actuator>
</mujoco>
