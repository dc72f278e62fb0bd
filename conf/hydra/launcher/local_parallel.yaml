# Parallel sweep on this machine: joblib runs the jobs of a multirun in separate worker processes.
#   pinrl-train -m hydra/launcher=local_parallel learner.gamma=0.7,0.8,0.9
#   pinrl-train -m hydra/launcher=local_parallel hydra.launcher.n_jobs=4 seed=0,1,2,3
# Every field of Hydra's joblib preset can be overridden as hydra.launcher.<field>.
defaults:
  - joblib

# Jobs running at the same time (-1: one per CPU core). Each job also uses torch's threads; with
# many jobs per machine, OMP_NUM_THREADS=1 avoids oversubscribing the cores.
n_jobs: 2
