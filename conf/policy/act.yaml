# LeRobot ACT (action chunking transformer) for backend=lerobot, from scratch by default
# (policy.path=<pretrained_model folder> to fine-tune one). The output loads in infer.py as model=act.
type: act
path: ""
overrides: {}     # ACTConfig fields, e.g. +policy.overrides.chunk_size=50 +policy.overrides.n_action_steps=50
