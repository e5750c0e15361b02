# LeRobot ACT (action chunking transformer) for backend=lerobot, from scratch by default
# (policy.path=<pretrained_model folder> to fine-tune one). The output loads in infer.py as model=act.
type: act
path: ""
overrides:
  # ImageNet weights for the ResNet18 are a download at run time, which offline machines cannot
  # make: the backbone trains from scratch unless the torchvision cache holds them
  # (policy.overrides.pretrained_backbone_weights=ResNet18_Weights.IMAGENET1K_V1). From scratch its
  # batch norms train (joshua/train/finetune/norms.py); the checkpoint stays stock LeRobot ACT.
  pretrained_backbone_weights: null
  # more ACTConfig fields, e.g. +policy.overrides.chunk_size=50 +policy.overrides.n_action_steps=50
