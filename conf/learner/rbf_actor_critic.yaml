# The seed paper's learner (learners/rbf_actor_critic.py; schema RBFActorCriticConfig).
defaults:
  - rbf_actor_critic_schema

name: rbf_actor_critic
gamma: 0.8
critic_lr: 0.6            # eta; stable below 2/(1+gamma)^2 = 0.617 at gamma = 0.8
actor_lr: 0.9             # eta_A
u_max: 5.0
sigma0: 0.53
sigma_floor: 0.08
rbf:
  num_centres: [10, 10]
  low: [-0.3, -1.0]       # x from failure to failure; x_dot range: the paper is silent
  high: [0.3, 1.0]
  size: null              # null: 1 / grid spacing per dimension
failure_value: zero       # V(x') at a failure: zero | reinit | next
failure_penalty: 0.0
noise_hold_steps: 1       # the noise "time lookup table": a fresh sample every control step
clip_action: true         # u clipped to +-u_max
