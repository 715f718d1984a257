# What `python -m baselines.compare` (the main job, `make demo`) runs. Each entry: an env id, its
# kwargs, the classical policies that apply, and the episode count / seed shared by every policy.
# Shipped agents in data/agents/ trained on the env are added automatically, each in the control
# mode it was trained in.
comparisons:
  - env: ArmReach-v0
    env_kwargs: {control_mode: torque}
    policies: [ik, ik_nullspace, joint_trajectory, computed_torque, resolved_rate,
               resolved_rate_nullspace, impedance, osc]
    episodes: 100
    seed: 0
