<!--
  Panda-like arm (no end effector), written for lerobot-modem from the public Franka
  kinematics (Craig modified DH, franka docs); primitive geoms only, so CPU rendering stays ~1-3 ms.
  Base at (0, 0, 0.823) like the official MoDem-V2 scenes. lerobot_modem.envs.mjcf grafts an end
  effector (ee_*.xml) onto link7 and serves the result to the task scenes as "robot.xml".

  Actuators: position servos written as `general` + affine bias, force = kp*(ctrl - q) - kv*qd,
  force-limited at the Franka torque limits (87 / 12 N m) like the official sim. The safety monitor
  reads kp/kv back from this model and checks the *demanded* torque before that clamp.
  Gravity is compensated by the bodies' gravcomp (the real Franka compensates gravity internally).
-->
<mujoco model="panda_arm">
  <compiler angle="radian" autolimits="true"/>
  <!-- elliptic cones + impratio 10: grasped objects do not creep out of the fingers -->
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="256" offheight="256"/>
    <!-- shadows and multisampling cost 20-60x render time on CPU (docs/tasks.md#rendering); coarser
         tessellation of capsules/cylinders (16 x 8 instead of 28 x 16) saves another 25-40% -->
    <quality shadowsize="0" offsamples="0" numslices="16" numstacks="8"/>
  </visual>
  <default>
    <default class="panda">
      <joint axis="0 0 1" armature="0.1" damping="1" range="-2.8973 2.8973"/>
      <geom type="capsule" size="0.06" rgba="0.95 0.95 0.95 1" contype="1" conaffinity="1" density="500"/>
      <general dyntype="none" biastype="affine" ctrlrange="-2.8973 2.8973" forcerange="-87 87"/>
      <default class="wrist">
        <general forcerange="-12 12"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="link0" pos="0 0 0.823" childclass="panda">
      <geom type="cylinder" size="0.07 0.07" pos="0 0 0.07"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1"><joint name="joint1"/>
        <geom fromto="0 0 -0.13 0 0 -0.02"/>
        <body name="link2" quat="1 -1 0 0" gravcomp="1"><joint name="joint2" range="-1.7628 1.7628"/>
          <geom fromto="0 0 0 0 -0.2 0"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0" gravcomp="1"><joint name="joint3"/>
            <geom fromto="0 0 -0.1 0.0825 0 0" size="0.055"/>
            <body name="link4" pos="0.0825 0 0" quat="1 1 0 0" gravcomp="1"><joint name="joint4" range="-3.0718 -0.0698"/>
              <geom fromto="0 0 0 -0.0825 0.1 0" size="0.055"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0" gravcomp="1"><joint name="joint5"/>
                <geom fromto="0 0 -0.26 0 0 -0.05" size="0.05"/>
                <body name="link6" quat="1 1 0 0" gravcomp="1"><joint name="joint6" range="-0.0175 3.7525"/>
                  <geom fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0" quat="1 1 0 0" gravcomp="1"><joint name="joint7"/>
                    <geom type="cylinder" size="0.045 0.03" pos="0 0 0.06"/>
                    <site name="flange" pos="0 0 0.107" size="0.005" group="4"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- kp as the official MoDem-V2 Franka sim (870 / 120); kv near critical damping for our inertias -->
    <general class="panda" name="act_joint1" joint="joint1" gainprm="870" biasprm="0 -870 -80"/>
    <general class="panda" name="act_joint2" joint="joint2" gainprm="870" biasprm="0 -870 -80" ctrlrange="-1.7628 1.7628"/>
    <general class="panda" name="act_joint3" joint="joint3" gainprm="870" biasprm="0 -870 -60"/>
    <general class="panda" name="act_joint4" joint="joint4" gainprm="870" biasprm="0 -870 -60" ctrlrange="-3.0718 -0.0698"/>
    <general class="wrist" name="act_joint5" joint="joint5" gainprm="120" biasprm="0 -120 -8"/>
    <general class="wrist" name="act_joint6" joint="joint6" gainprm="120" biasprm="0 -120 -8" ctrlrange="-0.0175 3.7525"/>
    <general class="wrist" name="act_joint7" joint="joint7" gainprm="120" biasprm="0 -120 -6"/>
  </actuator>
</mujoco>
