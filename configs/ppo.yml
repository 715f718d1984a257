# PPO hyperparameters per env, in the RL Baselines3 Zoo format (hyperparams/ppo.yml):
#   python -m baselines.train --algo ppo --env ArmReach-v0
#   rl_zoo3 train --algo ppo --env ArmReach-v0 --gym-packages arm_envs --conf-file configs/ppo.yml
# (env_kwargs inside an entry needs rl_zoo3 with PR #504, after 2.7; older versions take
#  --env-kwargs control_mode:"'ee_delta'" on the command line instead.)
# String-valued dicts are the zoo's style; baselines.train parses them without eval.

# Control mode for RL: ee_delta (a bounded Cartesian step of the end effector per env step, joint
# servos with gravity compensation underneath). The policy only has to learn where to move, and it
# learns it in minutes. In torque mode it must also learn to hold the arm against gravity.
ArmReach-v0:
  env_kwargs: "dict(control_mode='ee_delta')"
  n_envs: 8
  n_timesteps: 300000
  policy: MultiInputPolicy
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.001
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64])"
