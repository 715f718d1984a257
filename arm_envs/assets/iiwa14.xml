<!--
  KUKA LBR iiwa 14 R820, written for arm-envs from the published parameters
  (joint frames, limits, link masses, centres of mass and inertias; see shared/DESIGN.md).

  Every body frame is the published joint frame: position = the joint origin in the parent
  link's frame, orientation = the published roll-pitch-yaw (URDF convention R = Rz(y) Ry(p) Rx(r))
  written as a quaternion, and each joint turns about the local z axis. A joint angle therefore
  means the same here as on the real robot and in other published models.

  Modelling choices that are not in the published tables (documented in the README):
  - joint damping 0.5 N m s/rad (the common choice) and an armature (reflected rotor inertia)
    of 0.1 kg m^2 per joint, which the real drives have through their 1:160 gears; it also keeps
    the light wrist stable at the 2 ms step;
  - the implicitfast integrator, so joint damping and actuator damping are integrated stably;
  - joint velocity limits (not a MuJoCo concept) are stored as the custom numeric
    "joint_velocity_limits" and enforced by the controllers, not by the physics.
  Collision: the arm's geoms collide with the floor (and with any scene geom of class "scene"),
  not with each other.
-->
<mujoco model="iiwa14">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <custom>
    <numeric name="joint_velocity_limits" data="1.4835 1.4835 1.7453 1.3090 2.2689 2.3562 2.3562"/>
  </custom>

  <default>
    <default class="iiwa">
      <joint axis="0 0 1" damping="0.5" armature="0.1"/>
      <!-- contype 2 / conaffinity 1: arm geoms touch the scene (contype 1, conaffinity 2)
           but never each other. -->
      <geom type="capsule" contype="2" conaffinity="1" condim="3" friction="0.8 0.02 0.001"
            rgba="0.93 0.48 0.13 1" group="0"/>
      <default class="shell">
        <geom rgba="0.90 0.90 0.90 1"/>
      </default>
      <default class="drive">
        <geom type="cylinder" rgba="0.25 0.25 0.27 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="iiwa">
      <inertial pos="-0.1 0 0.07" mass="5" diaginertia="0.05 0.06 0.03"/>
      <geom name="base_geom" class="drive" type="cylinder" size="0.11 0.07875" pos="0 0 0.07875"/>

      <body name="link1" pos="0 0 0.1575">
        <joint name="joint1" range="-2.96706 2.96706" actuatorfrcrange="-320 320"/>
        <inertial pos="0 -0.03 0.12" mass="5.76" diaginertia="0.033 0.0333 0.0123"/>
        <geom name="link1_geom" class="shell" size="0.075" fromto="0 0 0.02 0 0 0.2025"/>

        <body name="link2" pos="0 0 0.2025" quat="0 0 0.70710678 0.70710678">
          <joint name="joint2" range="-2.09440 2.09440" actuatorfrcrange="-320 320"/>
          <inertial pos="0.0003 0.059 0.042" mass="6.35" diaginertia="0.0305 0.0304 0.011"/>
          <geom name="link2_drive" class="drive" size="0.075 0.07" pos="0 0 0"/>
          <geom name="link2_geom" size="0.07" fromto="0 0 0 0 0.2045 0"/>

          <body name="link3" pos="0 0.2045 0" quat="0 0 0.70710678 0.70710678">
            <joint name="joint3" range="-2.96706 2.96706" actuatorfrcrange="-176 176"/>
            <inertial pos="0 0.03 0.13" mass="3.5" diaginertia="0.025 0.0238 0.0076"/>
            <geom name="link3_geom" class="shell" size="0.065" fromto="0 0 0 0 0 0.2155"/>

            <body name="link4" pos="0 0 0.2155" quat="0.70710678 0.70710678 0 0">
              <joint name="joint4" range="-2.09440 2.09440" actuatorfrcrange="-176 176"/>
              <inertial pos="0 0.067 0.034" mass="3.5" diaginertia="0.017 0.0164 0.006"/>
              <geom name="link4_drive" class="drive" size="0.065 0.065" pos="0 0 0"/>
              <geom name="link4_geom" size="0.06" fromto="0 0 0 0 0.1845 0"/>

              <body name="link5" pos="0 0.1845 0" quat="0 0 0.70710678 0.70710678">
                <joint name="joint5" range="-2.96706 2.96706" actuatorfrcrange="-110 110"/>
                <inertial pos="0.0001 0.021 0.076" mass="3.5" diaginertia="0.01 0.0087 0.00449"/>
                <geom name="link5_geom" class="shell" size="0.06" fromto="0 0 0 0 0 0.2155"/>

                <body name="link6" pos="0 0 0.2155" quat="0.70710678 0.70710678 0 0">
                  <joint name="joint6" range="-2.09440 2.09440" actuatorfrcrange="-40 40"/>
                  <inertial pos="0 0.0006 0.0004" mass="1.8" diaginertia="0.0049 0.0047 0.0036"/>
                  <geom name="link6_drive" class="drive" size="0.06 0.06" pos="0 0 0"/>
                  <geom name="link6_geom" size="0.055" fromto="0 0 0 0 0.081 0"/>

                  <body name="link7" pos="0 0.081 0" quat="0 0 0.70710678 0.70710678">
                    <joint name="joint7" range="-3.05433 3.05433" actuatorfrcrange="-40 40"/>
                    <inertial pos="0 0 0.02" mass="1.2" diaginertia="0.001 0.001 0.001"/>
                    <geom name="link7_geom" class="drive" size="0.045 0.0225" pos="0 0 0.0225"/>
                    <!-- the flange: the end-effector site sits on its outer face -->
                    <site name="ee" pos="0 0 0.045" size="0.01" rgba="0.1 0.6 1 1" group="1"/>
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
    <!-- Torque (motor) actuators at the real torque limits. Control modes that need position
         servos reconfigure these at run time (arm_envs.control), so one model serves all. -->
    <motor name="joint1" joint="joint1" ctrlrange="-320 320"/>
    <motor name="joint2" joint="joint2" ctrlrange="-320 320"/>
    <motor name="joint3" joint="joint3" ctrlrange="-176 176"/>
    <motor name="joint4" joint="joint4" ctrlrange="-176 176"/>
    <motor name="joint5" joint="joint5" ctrlrange="-110 110"/>
    <motor name="joint6" joint="joint6" ctrlrange="-40 40"/>
    <motor name="joint7" joint="joint7" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
