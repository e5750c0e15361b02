# @package hydra.launcher
# SLURM through hydra-submitit-launcher (`pip install hydra-submitit-launcher`):
#   python train.py -m hydra/launcher=slurm tracking.uri=http://<mlflow host>:5000 seed=0,1,2,3
# Jobs log to an `mlflow server` (not a shared sqlite file); the sweep dir must be on a shared disk.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 240
nodes: 1
tasks_per_node: 1
cpus_per_task: 8
gpus_per_node: 1
mem_gb: 64
partition: null
name: ${hydra.job.name}
additional_parameters: {}
array_parallelism: 64
