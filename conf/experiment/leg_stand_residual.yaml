# @package _global_
# leg_stand's task with SAC as a residual on the softened LQR (model inside):
# u = u_eq + clip(-diag(g) K dx, +-c) + a, from the same wide starts; learn 240 s, then deploy
# the mean action 240 s. g and c: `pinrl-soften robot=leg_stand learner=lqr` on leg_stand's
# box, --seed 777 (not the evaluation's starts). Measured against its target:
# docs/guides/contact.md (learned balance on the contact)
defaults:
  - leg_stand

learner:
  action_offset: lqr                          # with a = 0 the policy is the softened LQR
  prior_gain_scale: [0.587, 0.561, 1.13]      # g: ankle, knee, hip
  prior_clip: [179.2, 257.4, 159.3]           # c, N*m
  u_max: [50.0, 100.0, 50.0]                  # [100, 200, 100] on the plain LQR until 2026-12-25
