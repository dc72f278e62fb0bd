# The paper's actor-critic with MLPs (learners/mlp_actor_critic.py; schema MLPActorCriticConfig):
# residual-gradient critic V(x), noise-perturbed actor u = u_max tanh(A(x)) + sigma n, one net per seed.
defaults:
  - mlp_actor_critic_schema

name: mlp_actor_critic
gamma: 0.8
critic_lr: 0.01           # eta of the residual-gradient step on 0.5 delta^2 (through V(x) and V(x'))
actor_lr: 0.001           # eta_A of w_a <- w_a + eta_A delta sum_j n_j dA_j/dw_a (eq. 10); A moves
                          # by eta_A delta (|h|^2 + 1) n per step at start: keep eta_A * width << 1
hidden: [64, 64]          # hidden layer widths of both nets ([] = linear in the scaled observation)
actor_hidden: null        # the actor's own widths ([]: a saturated linear feedback); null: hidden
activation: tanh          # tanh | relu | elu | silu | softplus
zero_output: true         # last layers start at 0: V = A = 0 at start, like the paper's zero weights
obs_scale: null           # observation divided by this per dimension before the nets (null = 1)
obs_center: none          # none | equilibrium: the nets see (x - x_eq) / obs_scale
action_offset: none       # none | equilibrium: u = tau_eq + u_max tanh(A) + sigma n | lqr: u = u_LQR(x) + ...
u_max: null               # null: the robot's effort limit per joint; or a number, or a list [nu]
sigma0: 0.106             # a fraction of u_max per joint (0.106 * 5 = the paper's 0.53 N*m)
sigma_floor: 0.08
noise_time_constant: 0.0  # tau in s of Ornstein-Uhlenbeck noise (0 = white, the paper's table)
failure_value: zero       # V(x') at a failure: zero | reinit | next
failure_penalty: 0.0
clip_action: true         # u clipped to +-u_max per joint
critic_optimizer: sgd     # sgd | adam (adam's state is saved in the checkpoint)
# Switches beyond the paper (as in rbf_actor_critic; experiment=pendulum_mlp uses them).
critic_lr_normalized: false # true: sgd step critic_lr / ||d delta/dw||^2 (NLMS; needs critic_lr < 2)
actor_trace: 0.0            # lambda_A of the actor trace z <- gamma lambda_A z + sum_j n_j dA_j/dw_a
grad_clip: 0.0              # per-member bound on each net's step-direction norm (0 = off)
