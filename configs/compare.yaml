# What `python -m baselines.compare` (the main job, `make demo`) runs. Each entry: an env id, its
# kwargs, the classical policies that apply, and the episode count / seed shared by every policy.
# Shipped agents in data/agents/ trained on the env are added automatically, each in the control
# mode it was trained in.
comparisons:
  - env: ArmReach-v0
    env_kwargs: {control_mode: torque}
    policies: [ik, ik_nullspace, joint_trajectory, computed_torque, resolved_rate,
               resolved_rate_nullspace, impedance, osc, stiff_joint]
    episodes: 100
    seed: 0
  - env: ArmTrack-v0
    env_kwargs: {control_mode: torque, reference: joint}
    policies: [joint_trajectory, computed_torque]
    episodes: 50
    seed: 0
  - env: ArmTrack-v0
    env_kwargs: {control_mode: torque, reference: task}
    policies: [resolved_rate, resolved_rate_nullspace, impedance, osc]
    episodes: 50
    seed: 0
  - env: ArmImpedance-v0
    env_kwargs: {control_mode: torque}
    policies: [impedance, osc, stiff_joint]
    episodes: 50
    seed: 0
