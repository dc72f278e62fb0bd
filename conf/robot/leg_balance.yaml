# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=leg_balance
defaults:
  - leg_balance_schema
