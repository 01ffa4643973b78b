<!--
  K-Team Khepera IV, MJCF model for khepera-mj.

  Frames: x forward, y left, z up; the `base` frame sits on the floor under the centre of the
  body, so a pose (x, y, heading) is the base frame's position and yaw. Units: SI (m, kg, s, rad).
  Sources for every number: models/README.md.

  The `root` free joint lets this file stand alone and be included by scene.xml. The dm_control
  entity (khepera_mj.robot.KheperaIV) deletes it and the arena attaches the robot with its own
  free joint instead (dm_control allows a free joint only on a body that is a child of the world).
-->
<mujoco model="khepera_iv">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="khepera_iv">
      <default class="visual">
        <geom type="cylinder" contype="0" conaffinity="0" group="2" mass="0"/>
      </default>
      <default class="collision">
        <geom group="3" condim="3"/>
        <default class="caster">
          <!-- Passive ball caster: frictionless (condim 1) and priority 1 so the caster's condim
               wins over the floor's, otherwise the contact rubs and brakes the robot. -->
          <geom type="sphere" size="0.005" condim="1" priority="1"/>
        </default>
      </default>
      <default class="wheel">
        <joint type="hinge" axis="0 1 0" armature="1e-5" damping="0"/>
        <!-- Tyre: a thin ellipsoid (r 0.021 m, 3 mm wide) touches the floor at one point; a
             cylinder touches at both rim edges and their scrub slows turning by about 1 %.
             Friction 0.01, below any floor's: MuJoCo takes the larger coefficient of the pair,
             so the floor sets the grip. solref 0.004 (with solmix 1000, so the tyre's value
             wins the mix) keeps the sink under 0.02 mm; with the default 0.02 the tyre sank
             0.2 mm and the rolling radius shrank by 0.5 %. -->
        <geom type="ellipsoid" size="0.021 0.021 0.0015" group="3" condim="3" mass="0.01"
              friction="0.01 0.005 0.0001" solref="0.004 1" solmix="1000"/>
        <velocity kv="0.05" ctrlrange="-47.619 47.619" forcerange="-0.0171 0.0171"/>
        <default class="wheel_visual">
          <geom type="cylinder" size="0.021 0.0015" contype="0" conaffinity="0" group="2" mass="0"
                material="wheel_rubber"/>
        </default>
      </default>
      <default class="ir">
        <site type="box" size="0.002 0.004 0.0015" group="4" rgba="0.8 0.1 0.1 1"/>
      </default>
      <default class="ultrasonic">
        <site type="cylinder" size="0.004 0.001" group="4" rgba="0.1 0.6 0.8 1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="shell_top" rgba="0.16 0.16 0.17 1" specular="0.3" shininess="0.4"/>
    <material name="shell_band" rgba="0.2 0.2 0.8 1" specular="0.2"/>
    <material name="wheel_rubber" rgba="0.05 0.05 0.05 1"/>
    <material name="metal" rgba="0.85 0.85 0.88 1" specular="0.8" shininess="0.8"/>
    <material name="heading_marker" rgba="1.0 0.75 0.1 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="khepera_iv">
      <freejoint name="root"/>
      <!-- 0.540 kg in all: 0.520 kg here plus two 0.010 kg wheels. CoM on the wheel axis. -->
      <inertial pos="0 0 0.025" mass="0.52" diaginertia="7.59e-4 7.59e-4 1.274e-3"/>

      <!-- Shell: d 0.140 m, from 0.005 m (ground clearance) to 0.058 m (overall height).
           A capsule (radius 0.07, straight part 0.005-0.058 m): against walls and crates it is
           the cylinder's footprint, with MuJoCo's analytic capsule-box and capsule-capsule
           colliders instead of the general convex one. Its caps reach below the floor and
           above the shell, so it collides only with geoms whose conaffinity has bit 2
           (khepera_mj.geometry.SHELL_COLLISION_BIT: the arena's walls and obstacles), never
           with the floor. solref 0.004 (solmix 1000: the shell's value wins) keeps a push
           at 0.8 m/s under 0.3 mm deep; the default 0.02 let it sink 2 mm. -->
      <geom name="shell_collision" class="collision" type="capsule" size="0.07 0.0265"
            pos="0 0 0.0315" contype="2" conaffinity="2" solref="0.004 1" solmix="1000"/>
      <geom name="shell_band_visual" class="visual" size="0.07 0.00525" pos="0 0 0.01025"
            material="shell_band"/>
      <geom name="shell_top_visual" class="visual" size="0.0695 0.02125" pos="0 0 0.03675"
            material="shell_top"/>
      <geom name="heading_marker_visual" class="visual" type="box" size="0.015 0.006 0.0008"
            pos="0.048 0 0.0585" material="heading_marker"/>

      <geom name="front_caster" class="caster" pos="0.05 0 0.0055"/>
      <geom name="rear_caster" class="caster" pos="-0.05 0 0.0055"/>
      <geom name="front_caster_visual" class="visual" type="sphere" size="0.005"
            pos="0.05 0 0.0055" material="metal"/>
      <geom name="rear_caster_visual" class="visual" type="sphere" size="0.005"
            pos="-0.05 0 0.0055" material="metal"/>

      <body name="left_wheel" pos="0 0.0527 0.021">
        <joint name="left_wheel_joint" class="wheel"/>
        <geom name="left_wheel_collision" class="wheel" zaxis="0 1 0"/>
        <geom name="left_wheel_visual" class="wheel_visual" zaxis="0 1 0"/>
      </body>
      <body name="right_wheel" pos="0 -0.0527 0.021">
        <joint name="right_wheel_joint" class="wheel"/>
        <geom name="right_wheel_collision" class="wheel" zaxis="0 1 0"/>
        <geom name="right_wheel_visual" class="wheel_visual" zaxis="0 1 0"/>
      </body>

      <!-- IR proximity sensors on the rim (r 0.070 m, z 0.014 m), ir_0 straight ahead, then
           counter-clockwise every 45 deg. A rangefinder casts along its site's +z axis. -->
      <site name="ir_0_site" class="ir" pos="0.07 0 0.014" zaxis="1 0 0"/>
      <site name="ir_1_site" class="ir" pos="0.049497 0.049497 0.014" zaxis="0.707107 0.707107 0"/>
      <site name="ir_2_site" class="ir" pos="0 0.07 0.014" zaxis="0 1 0"/>
      <site name="ir_3_site" class="ir" pos="-0.049497 0.049497 0.014" zaxis="-0.707107 0.707107 0"/>
      <site name="ir_4_site" class="ir" pos="-0.07 0 0.014" zaxis="-1 0 0"/>
      <site name="ir_5_site" class="ir" pos="-0.049497 -0.049497 0.014" zaxis="-0.707107 -0.707107 0"/>
      <site name="ir_6_site" class="ir" pos="0 -0.07 0.014" zaxis="0 -1 0"/>
      <site name="ir_7_site" class="ir" pos="0.049497 -0.049497 0.014" zaxis="0.707107 -0.707107 0"/>

      <!-- Ultrasonic transducers (z 0.045 m) at -90, -45, 0, 45, 90 deg: us_0 points right. -->
      <site name="us_0_site" class="ultrasonic" pos="0 -0.07 0.045" zaxis="0 -1 0"/>
      <site name="us_1_site" class="ultrasonic" pos="0.049497 -0.049497 0.045" zaxis="0.707107 -0.707107 0"/>
      <site name="us_2_site" class="ultrasonic" pos="0.07 0 0.045" zaxis="1 0 0"/>
      <site name="us_3_site" class="ultrasonic" pos="0.049497 0.049497 0.045" zaxis="0.707107 0.707107 0"/>
      <site name="us_4_site" class="ultrasonic" pos="0 0.07 0.045" zaxis="0 1 0"/>

      <!-- Chase camera: behind and above, fixed to the body so it turns with the robot. -->
      <camera name="chase_camera" pos="-0.45 0 0.26" xyaxes="0 -1 0 0.5 0 0.866" fovy="50"/>
      <!-- Overhead camera: follows the robot's centre of mass, looks straight down, world-aligned. -->
      <camera name="overhead_camera" mode="trackcom" pos="0 0 0.9" xyaxes="1 0 0 0 1 0"
              fovy="50"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel_motor" class="wheel" joint="left_wheel_joint"/>
    <velocity name="right_wheel_motor" class="wheel" joint="right_wheel_joint"/>
  </actuator>

  <sensor>
    <jointpos name="left_wheel_encoder" joint="left_wheel_joint"/>
    <jointpos name="right_wheel_encoder" joint="right_wheel_joint"/>
    <jointvel name="left_wheel_encoder_vel" joint="left_wheel_joint"/>
    <jointvel name="right_wheel_encoder_vel" joint="right_wheel_joint"/>

    <rangefinder name="ir_0" site="ir_0_site"/>
    <rangefinder name="ir_1" site="ir_1_site"/>
    <rangefinder name="ir_2" site="ir_2_site"/>
    <rangefinder name="ir_3" site="ir_3_site"/>
    <rangefinder name="ir_4" site="ir_4_site"/>
    <rangefinder name="ir_5" site="ir_5_site"/>
    <rangefinder name="ir_6" site="ir_6_site"/>
    <rangefinder name="ir_7" site="ir_7_site"/>

    <rangefinder name="us_0" site="us_0_site"/>
    <rangefinder name="us_1" site="us_1_site"/>
    <rangefinder name="us_2" site="us_2_site"/>
    <rangefinder name="us_3" site="us_3_site"/>
    <rangefinder name="us_4" site="us_4_site"/>

    <framepos name="base_pos" objtype="xbody" objname="base"/>
    <framequat name="base_quat" objtype="xbody" objname="base"/>
    <framelinvel name="base_linvel" objtype="xbody" objname="base"/>
    <frameangvel name="base_angvel" objtype="xbody" objname="base"/>
  </sensor>
</mujoco>
