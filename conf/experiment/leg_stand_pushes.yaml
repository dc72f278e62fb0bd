# @package _global_
# experiment=leg_stand trained under random horizontal pushes at the hip while it learns, as
# pinrl-disturbance --push-at leg_left_3_joint tests it: through the physics over one period,
# once a second per robot on average, stopped before the deployed half. Why each value, and
# what it gives: docs/guides/contact.md (pushes through the contact)
defaults:
  - leg_stand

pushes:
  rate: 1.0              # pushes per simulated second per robot, while it learns
  at: leg_left_3_joint   # the hip's origin: p_x ~ U(-25, 25) N*s, as the force J^T p / dt
  size: [25.0]           # N*s: up to 1.7x the 15 N*s the LQR survives
  until: 0.45            # then none: 24 s to settle before the deployed half (0.5)
