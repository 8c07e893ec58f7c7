<!--
  Digit-like biped: our own simplified, serial-chain MJCF (primitive geoms only).

  Written for this project from the figures in docs/ROBOT.md (masses, CoMs,
  inertias, joint spacing, torque/speed limits, armature); geometry and numbers are rounded or
  refit, no file of the source model was copied.

  Structure (no closed loops, no equality constraints):
    pelvis (free joint, origin at the hip-roll height; torso + head lumped in as one body)
      per leg:  hip_roll (x) -> hip_yaw (z) -> hip_pitch (y) -> knee (y) -> ankle_pitch (y) -> ankle_roll (x)
                The Digit tarsus (driven 1:-1 by the knee through the achilles parallelogram) is folded
                into a rigid shin; the toe-motor/rod linkage is replaced by direct ankle pitch/roll joints.
      per arm:  shoulder_roll (x) -> shoulder_pitch (y) -> shoulder_yaw (z) -> elbow (y)
  Sign conventions: all hinge axes are +x/+y/+z of the pelvis frame at zero angle. Positive hip/knee/ankle
  pitch rotates the distal link backwards (knee > 0 is flexion); positive hip roll moves the left foot
  outward (+y) and the right foot inward.
  Torque limits: motor actuators with gear 1, ctrlrange in joint-torque units (docs/ROBOT.md "Actuators": gear x ctrlrange).
  The ankle box (40 Nm pitch, 12.5 Nm roll) keeps |1.66 tau_roll| + |0.52 tau_pitch| <= 42 Nm, the
  toe-motor limit (docs/WALKING.md sec. 6).
  Collision filtering (contype/conaffinity bits): 1 = floor, 2 = torso/hips/arms, 4 = left leg,
  8 = right leg. Every robot geom collides with the floor (a fall shows up as a non-foot contact);
  the two legs collide with each other (legs crossing); nothing else self-collides.
-->
<mujoco model="digit_serial">
  <compiler angle="radian" autolimits="true"/>
  <!-- impratio 10: MuJoCo's soft friction lets a sole creep under any sustained tangential force
       below the friction limit (0.2 mm/s at 1 N with impratio 1: standing feet slid apart); ten
       times stiffer friction than normal impedance stops that, as on a real floor -->
  <!-- timestep 1 ms (1 kHz physics, one mj_step per control tick): half the sim's physics CPU of
       0.5 ms (44 vs 108 us per tick on the slow machines of this kind), the walking suite passes
       with both whole-body laws; the contact (implicitfast, solref 0.005 = 5 timesteps) still holds -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" cone="pyramidal" solver="Newton"
          iterations="50" ls_iterations="20" impratio="10"/>

  <default>
    <joint damping="1" armature="0.1205"/>
    <geom density="0" rgba="0.55 0.58 0.62 1" condim="3" friction="1.0"/>
    <motor ctrllimited="true" gear="1"/>
    <default class="torso">
      <geom contype="2" conaffinity="1"/>
    </default>
    <default class="arm">
      <joint damping="2" armature="0.1738"/>
      <geom contype="2" conaffinity="1" rgba="0.35 0.38 0.42 1"/>
    </default>
    <default class="left_leg">
      <geom contype="4" conaffinity="9"/>
    </default>
    <default class="right_leg">
      <geom contype="8" conaffinity="5"/>
    </default>
    <default class="foot">
      <!-- docs/WALKING.md sec. 6: stiff solref makes the "swing Fz > 40 N" touchdown rule fire every step -->
      <geom type="box" size="0.1175 0.04 0.0115" pos="0.055 0 -0.0535" solref="0.005 1" friction="1.0"
            condim="3" rgba="0.2 0.2 0.22 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="15" rgba="0.8 0.85 0.8 1"
          condim="3" friction="1.0"/>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>

    <body name="pelvis" pos="0 0 0.99086">
      <freejoint name="root"/>
      <!-- torso/base of docs/ROBOT.md "Masses" (15.03 kg, CoM 0.259 m above the hip-roll height) -->
      <inertial pos="0.002 0 0.259" mass="15.028" diaginertia="0.376 0.344 0.099"/>
      <geom name="torso" class="torso" type="box" size="0.0975 0.087 0.245" pos="0 0 0.21"/>
      <geom name="head" class="torso" type="sphere" size="0.08" pos="0.02 0 0.54"/>
      <geom name="hips" class="torso" type="box" size="0.07 0.13 0.04" pos="-0.02 0 -0.01"/>
      <site name="imu" pos="0 0 0" size="0.01"/>

      <!-- ================= left leg ================= -->
      <body name="left_hip_roll_link" pos="0 0.091 0">
        <inertial pos="-0.031 0 -0.002" mass="0.915" diaginertia="0.00077 0.00115 0.00102"/>
        <joint name="left_hip_roll" axis="1 0 0" range="-0.5 1.0" armature="0.1738"/>
        <geom name="left_hip_roll_link" class="torso" type="sphere" size="0.045" pos="-0.03 0 0"/>
        <body name="left_hip_yaw_link" pos="-0.045 0.002 -0.0505">
          <inertial pos="0 0 -0.03" mass="0.819" diaginertia="0.00163 0.00193 0.00077"/>
          <joint name="left_hip_yaw" axis="0 0 1" range="-0.70 0.70" armature="0.0679"/>
          <geom name="left_hip_yaw_link" class="torso" type="cylinder" size="0.045 0.02" pos="0 0 -0.02"/>
          <body name="left_thigh" pos="0 0.007 -0.0675">
            <!-- hip-pitch body + knee motor (docs/ROBOT.md: 6.42 kg, mass concentrated near the hip) -->
            <inertial pos="0.02 0.02 -0.09" mass="6.422" diaginertia="0.0480 0.0500 0.0180"/>
            <joint name="left_hip_pitch" axis="0 1 0" range="-1.57 1.05"/>
            <geom name="left_thigh" class="left_leg" type="capsule" size="0.05" fromto="0 0 -0.03 0 0 -0.36"/>
            <body name="left_shin" pos="0 0 -0.43">
              <!-- knee + shin + tarsus + heel spring + toe cranks/rods lumped (docs/ROBOT.md: ~4.1 kg) -->
              <inertial pos="0 0 -0.13" mass="4.126" diaginertia="0.0620 0.0620 0.0060"/>
              <joint name="left_knee" axis="0 1 0" range="-0.10 2.40"/>
              <geom name="left_shin" class="left_leg" type="capsule" size="0.035" fromto="0 0 -0.02 0 0 -0.38"/>
              <body name="left_ankle_pitch_link" pos="0 0 -0.43">
                <inertial pos="0 0 0" mass="0.044" diaginertia="5e-6 5e-6 5e-6"/>
                <joint name="left_ankle_pitch" axis="0 1 0" range="-0.77 0.60" armature="0.0361"/>
                <body name="left_foot" pos="0 0 0">
                  <inertial pos="-0.007 0 -0.033" mass="0.531" diaginertia="0.0006 0.0019 0.0019"/>
                  <joint name="left_ankle_roll" axis="1 0 0" range="-0.60 0.60" armature="0.0361"/>
                  <geom name="left_foot" class="foot" contype="4" conaffinity="9"/>
                  <site name="left_sole" pos="0.055 0 -0.065" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ================= right leg (mirror y -> -y) ================= -->
      <body name="right_hip_roll_link" pos="0 -0.091 0">
        <inertial pos="-0.031 0 -0.002" mass="0.915" diaginertia="0.00077 0.00115 0.00102"/>
        <joint name="right_hip_roll" axis="1 0 0" range="-1.0 0.5" armature="0.1738"/>
        <geom name="right_hip_roll_link" class="torso" type="sphere" size="0.045" pos="-0.03 0 0"/>
        <body name="right_hip_yaw_link" pos="-0.045 -0.002 -0.0505">
          <inertial pos="0 0 -0.03" mass="0.819" diaginertia="0.00163 0.00193 0.00077"/>
          <joint name="right_hip_yaw" axis="0 0 1" range="-0.70 0.70" armature="0.0679"/>
          <geom name="right_hip_yaw_link" class="torso" type="cylinder" size="0.045 0.02" pos="0 0 -0.02"/>
          <body name="right_thigh" pos="0 -0.007 -0.0675">
            <inertial pos="0.02 -0.02 -0.09" mass="6.422" diaginertia="0.0480 0.0500 0.0180"/>
            <joint name="right_hip_pitch" axis="0 1 0" range="-1.57 1.05"/>
            <geom name="right_thigh" class="right_leg" type="capsule" size="0.05" fromto="0 0 -0.03 0 0 -0.36"/>
            <body name="right_shin" pos="0 0 -0.43">
              <inertial pos="0 0 -0.13" mass="4.126" diaginertia="0.0620 0.0620 0.0060"/>
              <joint name="right_knee" axis="0 1 0" range="-0.10 2.40"/>
              <geom name="right_shin" class="right_leg" type="capsule" size="0.035" fromto="0 0 -0.02 0 0 -0.38"/>
              <body name="right_ankle_pitch_link" pos="0 0 -0.43">
                <inertial pos="0 0 0" mass="0.044" diaginertia="5e-6 5e-6 5e-6"/>
                <joint name="right_ankle_pitch" axis="0 1 0" range="-0.77 0.60" armature="0.0361"/>
                <body name="right_foot" pos="0 0 0">
                  <inertial pos="-0.007 0 -0.033" mass="0.531" diaginertia="0.0006 0.0019 0.0019"/>
                  <joint name="right_ankle_roll" axis="1 0 0" range="-0.60 0.60" armature="0.0361"/>
                  <geom name="right_foot" class="foot" contype="8" conaffinity="5"/>
                  <site name="right_sole" pos="0.055 0 -0.065" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ================= left arm ================= -->
      <body name="left_shoulder_roll_link" pos="0 0.12 0.40">
        <inertial pos="0 0.02 0" mass="0.535" diaginertia="0.0003 0.0007 0.00076"/>
        <joint name="left_shoulder_roll" class="arm" axis="1 0 0" range="-1.31 1.31"/>
        <geom name="left_shoulder_roll_link" class="arm" type="sphere" size="0.045" pos="0 0.04 0"/>
        <body name="left_upper_arm" pos="0 0.07 0">
          <inertial pos="0 0 -0.12" mass="1.440" diaginertia="0.0090 0.0090 0.0012"/>
          <joint name="left_shoulder_pitch" class="arm" axis="0 1 0" range="-2.53 2.53"/>
          <geom name="left_upper_arm" class="arm" type="capsule" size="0.04" fromto="0 0 -0.02 0 0 -0.18"/>
          <body name="left_upper_arm2" pos="0 0 -0.18">
            <inertial pos="0 0 -0.09" mass="1.065" diaginertia="0.0070 0.0070 0.0007"/>
            <joint name="left_shoulder_yaw" class="arm" axis="0 0 1" range="-1.75 1.75" armature="0.0679"/>
            <geom name="left_upper_arm2" class="arm" type="capsule" size="0.035" fromto="0 0 0 0 0 -0.176"/>
            <body name="left_forearm" pos="0 0 -0.196">
              <inertial pos="0 0 -0.15" mass="0.551" diaginertia="0.0096 0.0096 0.0003"/>
              <joint name="left_elbow" class="arm" axis="0 1 0" range="-1.35 1.35"/>
              <geom name="left_forearm" class="arm" type="capsule" size="0.03" fromto="0 0 -0.02 0 0 -0.32"/>
            </body>
          </body>
        </body>
      </body>

      <!-- ================= right arm (mirror) ================= -->
      <body name="right_shoulder_roll_link" pos="0 -0.12 0.40">
        <inertial pos="0 -0.02 0" mass="0.535" diaginertia="0.0003 0.0007 0.00076"/>
        <joint name="right_shoulder_roll" class="arm" axis="1 0 0" range="-1.31 1.31"/>
        <geom name="right_shoulder_roll_link" class="arm" type="sphere" size="0.045" pos="0 -0.04 0"/>
        <body name="right_upper_arm" pos="0 -0.07 0">
          <inertial pos="0 0 -0.12" mass="1.440" diaginertia="0.0090 0.0090 0.0012"/>
          <joint name="right_shoulder_pitch" class="arm" axis="0 1 0" range="-2.53 2.53"/>
          <geom name="right_upper_arm" class="arm" type="capsule" size="0.04" fromto="0 0 -0.02 0 0 -0.18"/>
          <body name="right_upper_arm2" pos="0 0 -0.18">
            <inertial pos="0 0 -0.09" mass="1.065" diaginertia="0.0070 0.0070 0.0007"/>
            <joint name="right_shoulder_yaw" class="arm" axis="0 0 1" range="-1.75 1.75" armature="0.0679"/>
            <geom name="right_upper_arm2" class="arm" type="capsule" size="0.035" fromto="0 0 0 0 0 -0.176"/>
            <body name="right_forearm" pos="0 0 -0.196">
              <inertial pos="0 0 -0.15" mass="0.551" diaginertia="0.0096 0.0096 0.0003"/>
              <joint name="right_elbow" class="arm" axis="0 1 0" range="-1.35 1.35"/>
              <geom name="right_forearm" class="arm" type="capsule" size="0.03" fromto="0 0 -0.02 0 0 -0.32"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- docs/ROBOT.md "Actuators": joint torque limit = gear x motor ctrlrange; order == joint order -->
    <motor name="left_hip_roll" joint="left_hip_roll" ctrlrange="-113.0 113.0"/>
    <motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-79.2 79.2"/>
    <motor name="left_hip_pitch" joint="left_hip_pitch" ctrlrange="-216.9 216.9"/>
    <motor name="left_knee" joint="left_knee" ctrlrange="-231.3 231.3"/>
    <motor name="left_ankle_pitch" joint="left_ankle_pitch" ctrlrange="-40.0 40.0"/>
    <motor name="left_ankle_roll" joint="left_ankle_roll" ctrlrange="-12.5 12.5"/>
    <motor name="right_hip_roll" joint="right_hip_roll" ctrlrange="-113.0 113.0"/>
    <motor name="right_hip_yaw" joint="right_hip_yaw" ctrlrange="-79.2 79.2"/>
    <motor name="right_hip_pitch" joint="right_hip_pitch" ctrlrange="-216.9 216.9"/>
    <motor name="right_knee" joint="right_knee" ctrlrange="-231.3 231.3"/>
    <motor name="right_ankle_pitch" joint="right_ankle_pitch" ctrlrange="-40.0 40.0"/>
    <motor name="right_ankle_roll" joint="right_ankle_roll" ctrlrange="-12.5 12.5"/>
    <motor name="left_shoulder_roll" joint="left_shoulder_roll" ctrlrange="-113.0 113.0"/>
    <motor name="left_shoulder_pitch" joint="left_shoulder_pitch" ctrlrange="-113.0 113.0"/>
    <motor name="left_shoulder_yaw" joint="left_shoulder_yaw" ctrlrange="-79.2 79.2"/>
    <motor name="left_elbow" joint="left_elbow" ctrlrange="-113.0 113.0"/>
    <motor name="right_shoulder_roll" joint="right_shoulder_roll" ctrlrange="-113.0 113.0"/>
    <motor name="right_shoulder_pitch" joint="right_shoulder_pitch" ctrlrange="-113.0 113.0"/>
    <motor name="right_shoulder_yaw" joint="right_shoulder_yaw" ctrlrange="-79.2 79.2"/>
    <motor name="right_elbow" joint="right_elbow" ctrlrange="-113.0 113.0"/>
  </actuator>

  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
  </sensor>

  <keyframe>
    <!-- nominal stand: hip pitch -0.35, knee 0.7, ankle -0.35 rad (docs/WALKING.md sec. 6), feet flat;
         base height so that the soles touch z = 0. qpos order = joint order above. -->
    <key name="stand"
         qpos="0 0 0.99086 1 0 0 0
               0 0 -0.35 0.7 -0.35 0
               0 0 -0.35 0.7 -0.35 0
               0.1 0 0 -0.5
               -0.1 0 0 -0.5"/>
  </keyframe>
</mujoco>
