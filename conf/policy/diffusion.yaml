# LeRobot Diffusion Policy for backend=lerobot, from scratch by default (policy.path=<folder> to fine-tune).
# LeRobot's diffusion extra (diffusers) comes with the lerobot extra here.
type: diffusion
path: ""
overrides: {}     # DiffusionConfig fields, e.g. +policy.overrides.horizon=16 +policy.overrides.n_action_steps=8
