# The robustness study (python -m baselines.robustness --config configs/robustness.yaml): every
# policy of an entry on every axis and level, each cell the same seeds (seed .. seed+episodes-1),
# the world perturbed (arm_envs.perturbations) while every controller keeps its nominal model.
#
# axes: name -> the perturbation of each level. `field` sets one field to the level; `fields`
# sets each named field to level x its factor (noise on q and dq together); `fixed` adds fields
# that do not change with the level; `envs` limits the axis to those env ids. The nominal level
# (every field at its default) is run once per entry and policy and shared by the axes.
#
# entries: an env id, its env kwargs (the classical policies run with all of them; an agent keeps
# its own control mode and the mode's settings, as in the comparison), the classical policies and
# the trained agents (a policy spec: onnx:PATH loads without torch, in any Ray worker).
#
# Drives: the torque-mode entries run the classical controllers through the motors alone, the
# agents in the servo modes they were trained in (ee_delta, joint_delta: PD servos inside MuJoCo
# at every substep, on top of the drive's own nominal gravity compensation), so the same
# perturbation meets two kinds of loop. The joint_position entries put classical controllers on
# those same servos, and the torque-mode agent (ArmReach-v0_ppo_torque) drives the motors as the
# torque-mode controllers do: compare within a drive as well as across.
episodes: 30
seed: 0

axes:
  payload:
    label: payload at the flange (kg), 5 cm along the tool axis
    field: payload_mass
    fixed: {payload_com: [0.0, 0.0, 0.05]}
    levels: [0.0, 2.5, 5.0, 7.5, 10.0]
  link_mass:
    label: link masses, simulated over nominal
    field: link_mass_scale
    levels: [1.0, 1.15, 1.3, 1.5, 2.0]
  friction:
    label: Coulomb joint friction (N m)
    field: joint_frictionloss
    levels: [0.0, 1.0, 2.0, 5.0, 10.0]
  damping:
    label: viscous joint damping, over nominal
    field: joint_damping_scale
    levels: [1.0, 4.0, 10.0, 20.0, 40.0]
  torque_gain:
    label: drive torque gain (delivered over commanded)
    field: torque_gain
    levels: [1.0, 0.9, 0.8, 0.65, 0.5]
  delay:
    label: action delay (env steps of 20 ms)
    field: action_delay
    levels: [0, 1, 2, 3, 5]
  noise:
    label: encoder noise, q std (rad; dq std 10x in rad/s)
    fields: {q_noise_std: 1.0, dq_noise_std: 10.0}
    levels: [0.0, 0.001, 0.002, 0.005, 0.01]
  surface_offset:
    label: table height error (m, + = higher than believed)
    field: surface_offset
    levels: [-0.02, -0.01, 0.0, 0.01, 0.02]
    envs: [ArmImpedance-v0]
  surface_stiffness:
    label: table contact stiffness, over nominal
    field: surface_stiffness_scale
    levels: [0.1, 0.3, 1.0, 3.0, 10.0]
    envs: [ArmImpedance-v0]

entries:
  - env: ArmReach-v0
    env_kwargs: {control_mode: torque}
    policies: [joint_trajectory, computed_torque, resolved_rate, impedance, osc]
    agents:
      - onnx:data/agents/ArmReach-v0_ppo/model.onnx
      - onnx:data/agents/ArmReach-v0_ppo_dr/model.onnx
      - onnx:data/agents/ArmReach-v0_ppo_torque/model.onnx
  - env: ArmReach-v0
    env_kwargs: {control_mode: joint_position}
    policies: [joint_trajectory, resolved_rate]
  - env: ArmTrack-v0
    env_kwargs: {control_mode: torque, reference: joint}
    policies: [joint_trajectory, computed_torque]
    agents:
      - onnx:data/agents/ArmTrack-v0_ppo/model.onnx
  - env: ArmTrack-v0
    env_kwargs: {control_mode: joint_position, reference: joint}
    policies: [joint_trajectory]
  - env: ArmImpedance-v0
    env_kwargs: {control_mode: torque}
    policies: [impedance, osc, stiff_joint]
    agents:
      - onnx:data/agents/ArmImpedance-v0_ppo/model.onnx
      - onnx:data/agents/ArmImpedance-v0_ppo_dr/model.onnx

# --quick: the same code on a slice, for CI (seconds in-process): these entries, axes, levels only.
quick:
  episodes: 3
  axes: [payload, delay, surface_offset]
  levels: 3
  entries:
    - env: ArmReach-v0
      env_kwargs: {control_mode: torque}
      policies: [computed_torque, osc]
      agents: [onnx:data/agents/ArmReach-v0_ppo/model.onnx]
    - env: ArmImpedance-v0
      env_kwargs: {control_mode: torque}
      policies: [impedance]
      agents: []
