# @package _global_
# experiment=acrobot_swingup with SAC as a residual on the energy reference (uses the model).
# Why each value: docs/guides/presets.md#acrobot_swingup_residual
defaults:
  - acrobot_swingup

learner:
  action_offset: reference   # u = u_ref(x) + a, a ~ TanhNormal over +-u_max
  u_max: [1.0]               # N*m of learned correction on the elbow (the reference has 20)
