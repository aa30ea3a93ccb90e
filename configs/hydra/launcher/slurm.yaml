# SLURM through Hydra's submitit launcher (pip install -e '.[launchers]'):
#   cmpx loo -m seed=0,1,2,3,4 hydra/launcher=slurm hydra.launcher.partition=<yours>
# One job per sweep point, each in its own run directory under hydra.sweep.dir.
# A learning run needs 2 cores and well under 2 GB; a default protocol run takes
# under a minute, so the time limit is generous.
defaults:
  - submitit_slurm

timeout_min: 30
cpus_per_task: 2
mem_gb: 4
nodes: 1
tasks_per_node: 1
partition: null        # set to your cluster's partition
array_parallelism: 64  # at most this many jobs of the sweep at once
setup:                 # shell lines run before each job, e.g. activating the venv
  - export OMP_NUM_THREADS=1
