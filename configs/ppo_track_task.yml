# PPO for ArmTrack-v0 with the task-space reference, in RL Baselines3 Zoo's format. A file of its
# own because the zoo keys an entry by env id alone, and configs/ppo.yml's ArmTrack-v0 entry is
# the joint reference's (its tracking errors sit elsewhere in the observation):
#   python -m baselines.train --algo ppo --env ArmTrack-v0 --config configs/ppo_track_task.yml
#   python -m rl_zoo3.train --algo ppo --env ArmTrack-v0 --gym-packages arm_envs \
#       --conf-file configs/ppo_track_task.yml \
#       --env-kwargs control_mode:"'ee_delta'" reference:"'task'"

# ArmTrack-v0 with reference="task" (flat observation: q, dq, ee position and velocity, then
# ee_pos_ref, ee_vel_ref, ee_acc_ref from index 20, phase). Control mode for RL: ee_delta.
# TrackingErrorPolicy with the errors ee_pos_ref - ee_pos and ee_vel_ref - ee_vel (without them
# PPO with VecNormalize ends 300k steps at 10 cm RMS, no success; seed 0, not shipped).
# Measured on 2 shared CPU cores: data/agents/ArmTrack-v0_ppo_task/README.md.
ArmTrack-v0:
  env_kwargs: {control_mode: ee_delta, reference: task}
  n_envs: 8
  n_timesteps: 500000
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
