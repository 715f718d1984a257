# Gains of the classical controllers (baselines.make_policy reads them; keyword arguments override).
# Top-level keys are policy names; an optional `env:` maps env ids to overrides.
# Units: joint-space kp 1/s^2 and kd 1/s (the PD acts through the mass matrix); impedance
# stiffness N/m, rotational_stiffness N m/rad, damping N s/m, rotational_damping N m s/rad,
# nullspace_damping N m s/rad; OSC kp, kp_rot 1/s^2, kd, kd_rot 1/s (unit-mass task space);
# durations s (lengthened to respect velocity limits, capped at max_duration); max_speed m/s of
# the planned end-effector line; p_gain 1/s; approach_speed m/s (the guarded approach to a
# task's surface, see baselines.classical.task_space).
ik:
  kp: 100.0
  kd: 20.0
ik_nullspace:
  kp: 100.0
  kd: 20.0
  posture: course
joint_trajectory:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.2
computed_torque:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.2
resolved_rate:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  p_gain: 10.0
resolved_rate_nullspace:
  kp: 100.0
  kd: 20.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  p_gain: 10.0
  posture: course
  nullspace_gain: 1.0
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
