# Sweep on a Slurm cluster: submitit submits one job-array task per sweep job and waits for them.
#   pinrl-train -m hydra/launcher=slurm hydra.launcher.partition=cpu learner.gamma=0.7,0.8,0.9
# The sweep dir (hydra.sweep.dir) must be on a file system shared by the login and compute nodes:
# the sweep summary is read from the job dirs there. Any field of Hydra's submitit_slurm preset
# (qos, account, constraint, setup, additional_parameters, ...) can be set as hydra.launcher.<field>.
defaults:
  - submitit_slurm

# Wall-clock limit of each job in minutes (one 120 s paper run of 100 seeds takes ~1 min of CPU).
timeout_min: 30
# CPU cores per job: torch batches the seeds of a job over these threads.
cpus_per_task: 2
# Memory per job in GB (a run with num_seeds=100 needs well under 1 GB).
mem_gb: 4
# Slurm partition (sbatch --partition); null: the cluster's default partition.
partition: null
# Most array tasks running at the same time (sbatch --array=...%N).
array_parallelism: 64
# Shell lines run before the job starts, e.g. ["source .venv/bin/activate"]; null: none.
setup: null
