# @package _global_
# experiment=leg_balance trained under random pushes.
# Why each value: docs/guides/presets.md#leg_balance_pushes
defaults:
  - leg_balance

pushes:
  rate: 0.5
  size: [1.5]
