# Linear-quadratic regulator at the robot's equilibrium (learners/lqr.py; schema LQRConfig).
# A model-based baseline: u = u_eq - K (x - x_eq), K from the Riccati equation; learns nothing.
defaults:
  - lqr_schema

name: lqr
q_weights: null           # diagonal of Q, one weight per state entry (q, then v); null: Q = I
r_weight: 1.0             # R = r_weight * I on the torques
discrete: true            # true: discrete Riccati on the zero-order hold at env.dt; false: continuous
