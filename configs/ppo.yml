# PPO hyperparameters per env, in RL Baselines3 Zoo's format (its hyperparams/ppo.yml), keyed by
# env id. Both of these read this file, the first through rl_zoo3's own ExperimentManager:
#   python -m baselines.train --algo ppo --env ArmReach-v0
#   python -m rl_zoo3.train --algo ppo --env ArmReach-v0 --gym-packages arm_envs \
#       --conf-file configs/ppo.yml --env-kwargs control_mode:"'ee_delta'"
# rl_zoo3 (2.9.2) builds its evaluation env, and rl_zoo3.record_video its env, without an entry's
# env_kwargs: give them all again with --env-kwargs (README.md, "Reinforcement learning": the
# command line's replace the entry's, so ArmImpedance-v0 needs its kp and kd there too).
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

# ArmTrack-v0 with its default joint reference (flat observation: q, dq, ee position and
# velocity, then q_ref, dq_ref, ddq_ref from index 20, phase). Control mode for RL: joint_delta
# (a bounded step of the joint servos' targets per env step). The policy is TrackingErrorPolicy:
# the MLP also gets the tracking errors q_ref - q and dq_ref - dq (the `pairs`: reference start,
# measured start, length, into the observation), unnormalised (joint angles and speeds are of
# order one, and the errors must stay errors). Measured on 2 shared CPU cores, the numbers in
# data/agents/ArmTrack-v0_ppo/README.md. What did not learn (seed 0, 200k-400k steps each,
# stopped on a plateau, not shipped; docs/rl.md): joint_position (absolute servo targets), with
# VecNormalize or with the error features (final joint error 1.2-2.6 rad against the 0.05 rad RMS
# success); torque_gravcomp with the error features (0.13 rad, joints up to 1.9x their speed
# limits). The task reference needs other errors: configs/ppo_track_task.yml.
ArmTrack-v0:
  env_kwargs: {control_mode: joint_delta, reference: joint}
  n_envs: 8
  n_timesteps: 1000000
  policy: baselines.rl.agents.TrackingErrorPolicy
  normalize: false
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
    features_extractor_kwargs: {pairs: [[20, 0, 7], [27, 7, 7]]}

# ArmImpedance-v0 (flat observation: q, dq, ee position and velocity, then the reference's
# position and velocity from index 20, phase). Control mode for RL: ee_delta, with servo gains a
# quarter of the defaults (kp) and half (kd): with the default, stiff servos a target a few mm
# into the table already exceeds the 30 N limit, and PPO learns to stay off the surface (seed 0,
# stopped at 425k steps, not shipped: at most one of the 74 press steps in contact, no success,
# since the task asks for contact). TrackingErrorPolicy
# with the errors ee_pos_ref - ee_pos and ee_vel_ref - ee_vel, as for ArmTrack-v0. Measured on 2
# shared CPU cores: data/agents/ArmImpedance-v0_ppo/README.md (it presses, but does not meet the
# force limit and the recoveries together: the observation holds no force, and the servo
# target it moves is hidden).
ArmImpedance-v0:
  env_kwargs:
    control_mode: ee_delta
    kp: [200.0, 200.0, 100.0, 100.0, 50.0, 25.0, 12.5]
    kd: [40.0, 40.0, 20.0, 20.0, 7.5, 4.0, 2.0]
  n_envs: 8
  n_timesteps: 1000000
  policy: baselines.rl.agents.TrackingErrorPolicy
  normalize: false
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
    features_extractor_kwargs: {pairs: [[20, 14, 3], [23, 17, 3]]}
