# SAC hyperparameters per env, in the RL Baselines3 Zoo format (hyperparams/sac.yml):
#   python -m baselines.train --algo sac --env ArmReach-v0
#   rl_zoo3 train --algo sac --env ArmReach-v0 --gym-packages arm_envs --conf-file configs/sac.yml
# (env_kwargs inside an entry needs rl_zoo3 with PR #504, after 2.7; older versions take
#  --env-kwargs control_mode:"'ee_delta'" on the command line instead.)

# ArmReach-v0 is goal-conditioned (Dict observation, compute_reward), so SAC learns from
# hindsight: HerReplayBuffer relabels each stored step with goals reached later in its episode.
# Control mode for RL: ee_delta (bounded Cartesian steps of the end effector), as for PPO.
# buffer_size covers the whole run: the replay buffer is checkpointed for --resume, and its pickle
# holds all buffer_size slots, used or not.
ArmReach-v0:
  env_kwargs: "dict(control_mode='ee_delta')"
  n_envs: 1
  n_timesteps: 20000
  policy: MultiInputPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  buffer_size: 50000
  learning_starts: 1000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.95
  tau: 0.05
  ent_coef: auto
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[64, 64])"
