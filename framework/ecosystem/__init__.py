"""The adapters to other libraries: Gymnasium (gym.py), Stable-Baselines3 (sb3.py), and the
TensorBoard / W&B loggers (monitor.py). Nothing in the core imports them."""
