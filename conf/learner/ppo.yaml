# PPO from TorchRL's ClipPPOLoss and GAE (learners/ppo.py; schema PPOConfig): one policy per seed,
# each learning from its num_envs robots. The field docstrings: pinrl-train --cfg job, PPOConfig.
defaults:
  - ppo_schema

name: ppo
gamma: 0.99
lmbda: 0.95
clip_epsilon: 0.2
rollout_steps: 64
epochs: 4
minibatch_size: 64        # transitions of one member per Adam step (<= num_envs x rollout_steps)
lr: 0.0003
entropy_coef: 0.0
critic_coef: 0.5
max_grad_norm: 1.0
hidden: [64, 64]
activation: tanh
u_max: null
init_std: 0.5
action_offset: none
