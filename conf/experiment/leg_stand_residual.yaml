# @package _global_
# leg_stand's task with SAC as a residual on the LQR (model inside): u = u_LQR(x) + a, from the
# same wide starts; learn 240 s, then deploy the mean action 240 s. Measured against its target:
# docs/guides/contact.md (learned balance on the contact)
defaults:
  - leg_stand

learner:
  action_offset: lqr          # u = u_LQR(x) + a: with a = 0 the policy is the LQR
  u_max: [100.0, 200.0, 100.0]
