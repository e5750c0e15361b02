# LeRobot Diffusion Policy for backend=lerobot, from scratch by default (policy.path=<folder> to fine-tune).
# LeRobot's diffusion extra (diffusers) comes with the lerobot extra here.
type: diffusion
path: ""
overrides:
  # ImageNet weights for the ResNet18 are a download at run time, which offline machines cannot
  # make: the backbone trains from scratch unless the torchvision cache holds them
  # (policy.overrides.pretrained_backbone_weights=ResNet18_Weights.IMAGENET1K_V1).
  pretrained_backbone_weights: null
  # more DiffusionConfig fields, e.g. +policy.overrides.horizon=16 +policy.overrides.n_action_steps=8
