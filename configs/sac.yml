# SAC hyperparameters per env, in RL Baselines3 Zoo's format (its hyperparams/sac.yml), keyed by
# env id. Both of these read this file, the first through rl_zoo3's own ExperimentManager:
#   python -m baselines.train --algo sac --env ArmReach-v0
#   python -m rl_zoo3.train --algo sac --env ArmReach-v0 --gym-packages arm_envs \
#       --conf-file configs/sac.yml --env-kwargs control_mode:"'ee_delta'"
# rl_zoo3 (2.9.2) builds its evaluation env, and rl_zoo3.record_video its env, without an entry's
# env_kwargs: give them again with --env-kwargs (README.md, "Reinforcement learning").
# Dicts are YAML mappings (env_kwargs must be one: the zoo hands it to gym.make as is).
# replay_buffer_class is a name: rl_zoo3 eval()s it, baselines.train looks it up in a short list.

# ArmReach-v0 is goal-conditioned (Dict observation, compute_reward), so SAC learns from
# hindsight: HerReplayBuffer relabels each stored step with goals reached later in its episode.
# Control mode for RL: ee_delta (bounded Cartesian steps of the end effector), as for PPO.
# buffer_size covers the whole run: the replay buffer is checkpointed for --resume, and its pickle
# holds all buffer_size slots, used or not.
ArmReach-v0:
  env_kwargs: {control_mode: ee_delta}
  n_envs: 1
  n_timesteps: 20000
  policy: MultiInputPolicy
  normalize: {norm_obs: true, norm_reward: false}
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {goal_selection_strategy: future, n_sampled_goal: 4}
  buffer_size: 50000
  learning_starts: 1000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.95
  tau: 0.05
  ent_coef: auto
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [64, 64]}
