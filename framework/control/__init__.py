"""Model-based control and closed loops: LQR, the one closed-loop rollout, evaluation (basin)."""
