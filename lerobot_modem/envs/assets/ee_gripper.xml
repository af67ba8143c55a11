<!--
  Two-finger parallel gripper (Franka-Hand-like), grafted onto the arm's link7 by
  lerobot_modem.envs.mjcf. Fingers are slides of 0-4 cm each with their own position servos
  (commanded together); the TCP site sits between the fingertip pads.
-->
<mujoco model="ee_gripper">
  <default>
    <default class="finger">
      <joint axis="0 1 0" type="slide" range="0 0.04" armature="0.01" damping="5"/>
      <geom type="box" size="0.01 0.006 0.025" pos="0 0.006 0.025" rgba="0.2 0.2 0.2 1"
            friction="1.5 0.01 0.001" condim="4" mass="0.02"/>
      <!-- kp * (half block width + 1 cm squeeze) ~ 18 N per finger: a firm grasp that stays well
           under the 100 N contact-force limit, which counts grasp forces too -->
      <general biastype="affine" ctrlrange="-0.01 0.04" forcerange="-35 35" gainprm="500" biasprm="0 -500 -20"/>
    </default>
  </default>
  <worldbody>
    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834" gravcomp="1">
      <geom type="box" size="0.025 0.1 0.03" pos="0 0 0.03"/>
      <camera name="wrist" pos="0.05 0 0.0" xyaxes="0 1 0 1 0 0" fovy="75"/>
      <!-- TCP between the fingertip pads, 5 mm above the tips -->
      <site name="tcp" pos="0 0 0.1034" size="0.005" group="4"/>
      <body name="left_finger" pos="0 0 0.0584" gravcomp="1">
        <joint name="finger_left" class="finger"/><geom class="finger"/>
      </body>
      <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1" gravcomp="1">
        <joint name="finger_right" class="finger"/><geom class="finger"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="link7" body2="hand"/>
    <exclude body1="link6" body2="hand"/>
    <exclude body1="left_finger" body2="right_finger"/>
  </contact>
  <actuator>
    <general class="finger" name="act_finger_left" joint="finger_left"/>
    <general class="finger" name="act_finger_right" joint="finger_right"/>
  </actuator>
</mujoco>
