# pinrl's primary config. Groups: robot=, learner=, experiment= (a preset: it sets the other two).
# With no experiment, the robot's and learner's own defaults run: the paper's pendulum and learner.
# Schema: framework.config.TrainConfig (typos and wrong types are refused).
defaults:
  - base_config
  - _self_
  - robot: pendulum
  - learner: rbf_actor_critic
  - experiment: null

hydra:
  job:
    name: train
    chdir: false
  run:
    dir: outputs/${pinrl_run_name:${hydra:runtime.choices.experiment},${hydra:runtime.choices.robot},${hydra:runtime.choices.learner}}/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
  callbacks:
    sweep_summary:  # sweep_summary.csv/png in the sweep dir at the end of a multirun
      _target_: framework.tools.sweep.SweepSummary
