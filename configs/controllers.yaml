# Gains of the classical controllers (baselines.make_policy reads them; keyword arguments override).
# Top-level keys are policy names; an optional `env:` maps env ids to overrides.
# Units: joint-space kp 1/s^2 and kd 1/s (the PD acts through the mass matrix); impedance
# stiffness N/m, rotational_stiffness N m/rad, damping N s/m, rotational_damping N m s/rad,
# nullspace_damping N m s/rad; OSC kp, kp_rot 1/s^2, kd, kd_rot 1/s (unit-mass task space);
# durations s (lengthened to respect velocity limits, capped at max_duration); max_speed m/s of
# the planned end-effector line; p_gain 1/s; approach_speed m/s (the guarded approach to a
# task's surface, see baselines.classical.task_space).
# Limits (every controller; baselines.classical.common.JointLimits): velocity_margin is the
# fraction of each drive's velocity limit a controller plans and commands up to, joint_margin
# (rad) the distance it keeps from each end of a joint's range, braking_acceleration (rad/s^2)
# the deceleration it plans to stop with in front of a range's end. The env judges the real
# limits at every physics substep (info joint_velocity_violation, joint_limit_violation;
# safety_stop=True ends the episode at one); the margins leave room for what a 50 Hz controller
# on a nominal model cannot see coming within a step (contacts, pushes, model error).
ik:
  kp: 100.0
  kd: 20.0
  velocity_margin: 0.9
  joint_margin: 0.05
ik_nullspace:
  kp: 100.0
  kd: 20.0
  posture: course
  velocity_margin: 0.9
  joint_margin: 0.05
# The plans' durations are lengthened until the quintic's peak speed is velocity_margin times
# the limits, up to max_duration; a longer move runs at that speed (the PD's velocity limit)
# behind its plan. 2.0 s rather than 2.2: with the 0.9 margin 23 of 100 ArmReach-v0 moves need
# more than 2.2 s as quintics; capped at 2.0 they arrive sooner at the limited speed and settle
# to 1 mm within the last 0.5 s in 98 (joint_trajectory) / 95 (computed_torque) episodes, against
# 83 / 94 at 2.2.
joint_trajectory:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.0
  velocity_margin: 0.9
  joint_margin: 0.05
computed_torque:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.0
  velocity_margin: 0.9
  joint_margin: 0.05
resolved_rate:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  p_gain: 10.0
  velocity_margin: 0.9
  joint_margin: 0.05
resolved_rate_nullspace:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  p_gain: 10.0
  posture: course
  nullspace_gain: 1.0
  velocity_margin: 0.9
  joint_margin: 0.05
impedance:
  stiffness: 400.0
  rotational_stiffness: 50.0
  # damping: none given, so D = zeta (Lambda^1/2 K^1/2 + K^1/2 Lambda^1/2) from the task-space
  # inertia, critically damped (zeta = 1) in every direction at every configuration
  damping_ratio: 1.0
  nullspace_damping: 5.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  velocity_margin: 0.9
  joint_margin: 0.05
  env:
    # Position only (orientation free): with the start orientation held, many targets need a
    # wrist beyond joint 6's limit (measured 30 % success on ArmReach-v0, 60 % on ArmTrack-v0).
    ArmReach-v0: {orientation: free}
    ArmTrack-v0: {orientation: free}
    # The tool face lands flat on the table (tool axis along the normal): the arm's ~10 kg
    # effective mass stops within milliseconds, about 400 N per m/s of touch-down speed, and the
    # task's press reaches the table at 0.14 m/s (50 N). The guarded approach slows the last
    # 2 cm to 0.03 m/s. Measured over 20 episodes (seeds 0..19): 100 % success, peak contact
    # force (per physics substep) 18.7 N max, 16.1 N mean; without the guard 0 % (46-57 N).
    ArmImpedance-v0: {approach_speed: 0.03}
osc:
  kp: 100.0
  kd: 20.0
  kp_rot: 100.0
  kd_rot: 20.0
  nullspace_kp: 10.0
  nullspace_kd: 5.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  velocity_margin: 0.9
  # 0.02 rad, not 0.05: on ArmImpedance-v0 some surface poses need the elbow (joint 4) within
  # 0.05 rad of its range's end; held there, the arm lags its reference and touches down at up
  # to 28.6 N (20 episodes at 0.05), against 22.4 N at 0.02.
  joint_margin: 0.02
  env:
    # Position only, as for impedance (measured 30 % / 60 % success with the orientation held).
    ArmReach-v0: {orientation: free}
    ArmTrack-v0: {orientation: free}
    # Softer along the table's normal (z): the press force is Lambda_zz kp_z times the 3 cm the
    # reference goes into the table (about 10 kg x 40 / s^2 x 0.03 m = 12 N; kd_z = 2 sqrt(kp_z),
    # critical), and the guarded approach as for impedance. Measured over 20 episodes: 100 %
    # success, peak contact force 19.5 N max, 15.0 N mean; unguarded 0 % (40-60 N).
    ArmImpedance-v0:
      kp: [100.0, 100.0, 40.0]
      kd: [20.0, 20.0, 12.6]
      approach_speed: 0.03
stiff_joint:
  kp: 900.0
  kd: 60.0
  velocity_margin: 0.9
  joint_margin: 0.05
