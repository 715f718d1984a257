<!--
  KUKA LBR iiwa 14 R820 for arm-envs, written from KUKA's published LBR iiwa 14 R820 data as
  tabulated in shared/DESIGN.md.

  Published parameters (KUKA's LBR iiwa 14 R820 data):
  - joint frames: each body frame is the published joint frame, position = the joint origin in
    the parent link's frame, orientation = the published roll-pitch-yaw (URDF convention
    R = Rz(y) Ry(p) Rx(r)) written as a quaternion; each joint turns about its local z axis, so
    a joint angle means the same here as on the real robot and in other published models;
  - joint limits (range), torque limits (actuatorfrcrange and the motors' ctrlrange) and joint
    velocity limits (the custom numeric "joint_velocity_limits": MuJoCo has no velocity limit,
    the controllers enforce it);
  - link masses and centres of mass (inertial pos, mass), base included;
  - diagonal link inertias in each link's own frame (Ixx Iyy Izz), as corrected in 2023 (an
    earlier, widely copied description had the y and z axes of links 2, 4 and 6 swapped, and x
    and y of link 1), as DESIGN.md tabulates them; MuJoCo Menagerie's kuka_iiwa_14 (commit
    c71a0fa7) encodes the same tensors, written as diagonal inertias in rotated inertial frames.

  Modelling choices that are not published (ours unless said otherwise):
  - joint damping 0.5 N m s/rad: the common modelling choice for this arm;
  - armature 0.1 kg m^2 per joint: the drives' reflected rotor inertia (their 1:160 gears make
    it large on the real arm), our value; it also keeps the light wrist stable at the 2 ms step;
  - integrator implicitfast, so joint damping and the position servos' damping are integrated
    implicitly (stable at large gains), and a 2 ms timestep (MuJoCo's default);
  - contact: condim 3 (tangential friction only, so the torsional and rolling coefficients are
    unused), sliding friction 0.8 (a dry-contact value; a scene geom may set its own), MuJoCo's
    default solref and solimp;
  - the base's inertia tensor: a fixed base is welded to the world, so its inertia (and mass)
    do not enter the dynamics; the values are only plausible;
  - collision geometry: capsules and cylinders approximating each link's shell (no meshes); the
    arm's geoms collide with the floor and with any scene geom of class "scene", not with each
    other;
  - a tool plate on the flange (body "tool_plate"): an aluminium disc, radius 0.055 m (wider
    than the 0.045 m flange), 0.01 m thick, density 2700 kg/m^3, so mass 0.2566 kg and the
    inertia of a solid cylinder. Its outer face is the outermost geometry of the wrist along the
    tool axis, and the end-effector site "ee" sits at its centre; the site "flange" marks the
    published flange face (1.306 m above the base at q = 0).
-->
<mujoco model="iiwa14">
  <compiler angle="radian" autolimits="true"/>
  <!-- implicitfast and 2 ms: our choice, see above. -->
  <option timestep="0.002" integrator="implicitfast"/>

  <custom>
    <!-- published maximum joint speeds (rad/s), joints 1-7 -->
    <numeric name="joint_velocity_limits" data="1.4835 1.4835 1.7453 1.3090 2.2689 2.3562 2.3562"/>
  </custom>

  <default>
    <default class="iiwa">
      <!-- damping: the common modelling choice; armature: reflected rotor inertia, our choice -->
      <joint axis="0 0 1" damping="0.5" armature="0.1"/>
      <!-- contype 2 / conaffinity 1: arm geoms touch the scene (contype 1, conaffinity 2)
           but never each other. condim 3 and friction: our choice, see above. -->
      <geom type="capsule" contype="2" conaffinity="1" condim="3" friction="0.8 0.02 0.001"
            rgba="0.93 0.48 0.13 1" group="0"/>
      <default class="shell">
        <geom rgba="0.90 0.90 0.90 1"/>
      </default>
      <default class="drive">
        <geom type="cylinder" rgba="0.25 0.25 0.27 1"/>
      </default>
      <default class="tool">
        <geom type="cylinder" rgba="0.72 0.74 0.77 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="iiwa">
      <!-- mass and CoM published; the inertia tensor is ours (no effect on a fixed base) -->
      <inertial pos="-0.1 0 0.07" mass="5" diaginertia="0.05 0.06 0.03"/>
      <geom name="base_geom" class="drive" type="cylinder" size="0.11 0.07875" pos="0 0 0.07875"/>

      <!-- Link frames, limits, masses, CoMs and inertias below: published (see above). -->
      <body name="link1" pos="0 0 0.1575">
        <joint name="joint1" range="-2.96706 2.96706" actuatorfrcrange="-320 320"/>
        <inertial pos="0 -0.03 0.12" mass="5.76" diaginertia="0.0333 0.033 0.0123"/>
        <geom name="link1_geom" class="shell" size="0.075" fromto="0 0 0.02 0 0 0.2025"/>

        <!-- rpy (pi/2, 0, pi) -->
        <body name="link2" pos="0 0 0.2025" quat="0 0 0.70710678 0.70710678">
          <joint name="joint2" range="-2.09440 2.09440" actuatorfrcrange="-320 320"/>
          <inertial pos="0.0003 0.059 0.042" mass="6.35" diaginertia="0.0305 0.011 0.0304"/>
          <geom name="link2_drive" class="drive" size="0.075 0.07" pos="0 0 0"/>
          <geom name="link2_geom" size="0.07" fromto="0 0 0 0 0.2045 0"/>

          <!-- rpy (pi/2, 0, pi) -->
          <body name="link3" pos="0 0.2045 0" quat="0 0 0.70710678 0.70710678">
            <joint name="joint3" range="-2.96706 2.96706" actuatorfrcrange="-176 176"/>
            <inertial pos="0 0.03 0.13" mass="3.5" diaginertia="0.025 0.0238 0.0076"/>
            <geom name="link3_geom" class="shell" size="0.065" fromto="0 0 0 0 0 0.2155"/>

            <!-- rpy (pi/2, 0, 0) -->
            <body name="link4" pos="0 0 0.2155" quat="0.70710678 0.70710678 0 0">
              <joint name="joint4" range="-2.09440 2.09440" actuatorfrcrange="-176 176"/>
              <inertial pos="0 0.067 0.034" mass="3.5" diaginertia="0.017 0.006 0.0164"/>
              <geom name="link4_drive" class="drive" size="0.065 0.065" pos="0 0 0"/>
              <geom name="link4_geom" size="0.06" fromto="0 0 0 0 0.1845 0"/>

              <!-- rpy (-pi/2, pi, 0) -->
              <body name="link5" pos="0 0.1845 0" quat="0 0 0.70710678 0.70710678">
                <joint name="joint5" range="-2.96706 2.96706" actuatorfrcrange="-110 110"/>
                <inertial pos="0.0001 0.021 0.076" mass="3.5" diaginertia="0.01 0.0087 0.00449"/>
                <geom name="link5_geom" class="shell" size="0.06" fromto="0 0 0 0 0 0.2155"/>

                <!-- rpy (pi/2, 0, 0) -->
                <body name="link6" pos="0 0 0.2155" quat="0.70710678 0.70710678 0 0">
                  <joint name="joint6" range="-2.09440 2.09440" actuatorfrcrange="-40 40"/>
                  <inertial pos="0 0.0006 0.0004" mass="1.8" diaginertia="0.0049 0.0036 0.0047"/>
                  <geom name="link6_drive" class="drive" size="0.06 0.06" pos="0 0 0"/>
                  <!-- The wrist housing: its round end stops at link7's origin (y = 0.081),
                       0.055 m behind the tool plate's face. -->
                  <geom name="link6_geom" size="0.055" fromto="0 0 0 0 0.026 0"/>

                  <!-- rpy (-pi/2, pi, 0); link7's z axis is the tool axis -->
                  <body name="link7" pos="0 0.081 0" quat="0 0 0.70710678 0.70710678">
                    <joint name="joint7" range="-3.05433 3.05433" actuatorfrcrange="-40 40"/>
                    <inertial pos="0 0 0.02" mass="1.2" diaginertia="0.001 0.001 0.001"/>
                    <!-- joint 7's drive up to the flange face (z = 0.045) -->
                    <geom name="link7_geom" class="drive" size="0.045 0.0225" pos="0 0 0.0225"/>
                    <!-- the end effector: centre of the tool plate's outer face, oriented as
                         link7 (z = the tool axis, out of the flange) -->
                    <site name="ee" pos="0 0 0.055" size="0.01" rgba="0.1 0.6 1 1" group="1"/>
                    <!-- the published flange face: 1.306 m above the base at q = 0 -->
                    <site name="flange" pos="0 0 0.045" size="0.008" rgba="0.9 0.2 0.2 1" group="1"/>

                    <!-- The tool plate (our choice, see above): fixed to the flange, no joint;
                         its own body keeps link7's published mass and inertia as they are. -->
                    <body name="tool_plate" pos="0 0 0.045">
                      <inertial pos="0 0 0.005" mass="0.2566" diaginertia="0.0001962 0.0001962 0.0003881"/>
                      <geom name="tool_plate_geom" class="tool" size="0.055 0.005" pos="0 0 0.005"/>
                    </body>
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
    <!-- Torque (motor) actuators at the published torque limits. Control modes that need
         position servos reconfigure these at run time (arm_envs.control), so one model serves
         all. -->
    <motor name="joint1" joint="joint1" ctrlrange="-320 320"/>
    <motor name="joint2" joint="joint2" ctrlrange="-320 320"/>
    <motor name="joint3" joint="joint3" ctrlrange="-176 176"/>
    <motor name="joint4" joint="joint4" ctrlrange="-176 176"/>
    <motor name="joint5" joint="joint5" ctrlrange="-110 110"/>
    <motor name="joint6" joint="joint6" ctrlrange="-40 40"/>
    <motor name="joint7" joint="joint7" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
