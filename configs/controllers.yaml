# Gains of the classical controllers (baselines.make_policy reads them; keyword arguments override).
# Top-level keys are policy names; an optional `env:` maps env ids to overrides.
# Units: joint-space kp 1/s^2 and kd 1/s (the PD acts through the mass matrix); impedance
# stiffness N/m, damping N s/m, nullspace_damping N m s/rad; OSC kp 1/s^2, kd 1/s (unit-mass task
# space); durations s (lengthened to respect velocity limits, capped at max_duration);
# max_speed m/s of the planned end-effector line; p_gain 1/s.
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
  damping: 60.0
  nullspace_damping: 5.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  env:
    # more damping softens the touch-down on the table (peak force) without slowing the
    # recovery from pulses; measured over 20 episodes: 95 % success, peak contact 32 N max
    ArmImpedance-v0: {damping: 100.0}
osc:
  kp: 100.0
  kd: 20.0
  nullspace_kp: 10.0
  nullspace_kd: 5.0
  duration: 1.0
  max_duration: 2.2
  max_speed: 1.0
  env:
    # softer along the table's normal (z): the default pushes 43 N into it (limit 30 N)
    ArmImpedance-v0: {kp: [100.0, 100.0, 25.0], kd: [20.0, 20.0, 10.0]}
stiff_joint:
  kp: 900.0
  kd: 60.0
