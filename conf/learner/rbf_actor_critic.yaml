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
# Learner switches beyond the paper (experiment=pendulum_robust); these defaults are the paper's eq. 9-11.
actor_tanh_gradient: false  # true: actor step along u_max(1 - tanh^2 A) phi instead of phi
actor_trace: 0.0            # lambda_A of the actor eligibility trace (0 = eq. 10)
critic_trace: 0.0           # lambda of the critic trace along phi - gamma phi' (0 = eq. 9)
critic_lr_normalized: false # true: critic step critic_lr / ||phi - gamma phi'||^2 (needs critic_lr < 2)
noise_time_constant: 0.0    # tau in s of Ornstein-Uhlenbeck noise (0 = white, the paper's table)
action_offset: none         # none (eq. 11) | lqr: u = u_LQR(x) + the learned part (residual on the LQR; uses the model)
