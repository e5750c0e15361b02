# LeRobot Diffusion Policy for backend=lerobot, from scratch by default (policy.path=<folder> to fine-tune).
# Needs LeRobot's diffusion extra (`pip install 'lerobot[diffusion]'`: diffusers), which the lerobot extra here does not pull in.
type: diffusion
path: ""
overrides: {}     # DiffusionConfig fields, e.g. +policy.overrides.horizon=16 +policy.overrides.n_action_steps=8
