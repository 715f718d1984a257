# PPO hyperparameters per env, in RL Baselines3 Zoo's format (its hyperparams/ppo.yml), keyed by
# env id. Both of these read this file, the first through rl_zoo3's own ExperimentManager:
#   python -m baselines.train --algo ppo --env ArmReach-v0
#   python -m rl_zoo3.train --algo ppo --env ArmReach-v0 --gym-packages arm_envs \
#       --conf-file configs/ppo.yml --env-kwargs control_mode:"'ee_delta'"
# rl_zoo3 (2.9.2) builds its evaluation env, and rl_zoo3.record_video its env, without an entry's
# env_kwargs: give them again with --env-kwargs (README.md, "Reinforcement learning").
# Dicts are YAML mappings (env_kwargs must be one: the zoo hands it to gym.make as is). The zoo's
# "dict(...)" strings also work for policy_kwargs, normalize and replay_buffer_kwargs; rl_zoo3
# eval()s them, baselines.train parses them as literals (baselines/rl/zoo_config.py).

# ArmReach-v0. Control mode for RL: ee_delta (a bounded Cartesian step of the end effector per
# env step; joint servos with gravity compensation underneath), so the policy only has to learn
# where to move. Measured on 2 shared CPU cores: 95 % success after ~125k env steps (~2-3 min).
# The policy is MultiInputPolicy plus the goal error desired - achieved as an input feature
# (GoalErrorPolicy); without it PPO stalls at 10-20 cm final distance (< 15 % success) in 300k
# steps, whatever the other settings. The goals therefore stay in metres: only `observation` is
# normalised. In torque mode (--env-kwargs '{"control_mode": "torque"}') the policy must also
# learn to hold the arm against gravity; see data/agents/ArmReach-v0_ppo_torque.
ArmReach-v0:
  env_kwargs: {control_mode: ee_delta}
  n_envs: 8
  n_timesteps: 300000
  policy: baselines.rl.agents.GoalErrorPolicy
  normalize: {norm_obs_keys: [observation]}
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.001
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64]}

# ArmTrack-v0 (flat observation with the joint reference q_ref, dq_ref, ddq_ref). Control mode
# for RL: joint_position (the reference is in joint space; the policy learns the servo targets
# that track it). A starting point from ArmReach-v0's settings: not tuned or benchmarked yet.
ArmTrack-v0:
  env_kwargs: {control_mode: joint_position}
  n_envs: 8
  n_timesteps: 500000
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}

# ArmImpedance-v0 (flat observation with the end-effector reference). Control mode for RL:
# ee_delta (the reference is Cartesian; the servos' stiffness sets the compliance under the force
# pulses). A starting point: not tuned or benchmarked yet.
ArmImpedance-v0:
  env_kwargs: {control_mode: ee_delta}
  n_envs: 8
  n_timesteps: 500000
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64]}
