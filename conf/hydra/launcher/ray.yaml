# @package hydra.launcher
# Ray through hydra-ray-launcher (`pip install hydra-ray-launcher`), on a running Ray cluster:
#   ray start --head ...; python train.py -m hydra/launcher=ray tracking.uri=http://<mlflow host>:5000 seed=0,1,2,3
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: auto          # join the running cluster (null = start a local one)
  remote:
    num_gpus: 1
    num_cpus: 8
