"""Batch norms that learn in a vision backbone trained from scratch.

LeRobot builds ACT's ResNet with FrozenBatchNorm2d. That is right for ImageNet weights, whose
statistics it keeps; from scratch (the default offline: nothing downloads the weights) the frozen
layers are the identity, mean 0 and variance 1, and the un-normalised ResNet barely learns from the
cameras: the policy replays the demonstrations' mean path whatever the image shows. LeRobot's own
Diffusion Policy swaps its norms when it trains from scratch (`use_group_norm`); ACT has no such
option, so here each frozen layer becomes a BatchNorm2d that starts from the frozen values and
learns. The checkpoint keeps FrozenBatchNorm2d's four tensors, so stock `ACTPolicy.from_pretrained`
loads it, and its frozen layers compute exactly the trained ones' eval mode.
"""

from __future__ import annotations

import torch
from torchvision.ops.misc import FrozenBatchNorm2d

FROZEN_TENSORS = ("weight", "bias", "running_mean", "running_var")


class CheckpointBatchNorm2d(torch.nn.BatchNorm2d):
    """BatchNorm2d that saves FrozenBatchNorm2d's state dict (no num_batches_tracked). It never loads
    one: a resume or fine-tune builds LeRobot's frozen layers, loads them, then swaps again."""

    def _save_to_state_dict(self, destination, prefix, keep_vars):
        super()._save_to_state_dict(destination, prefix, keep_vars)
        destination.pop(prefix + "num_batches_tracked", None)


def train_backbone_norms(policy: torch.nn.Module) -> int:
    """Each FrozenBatchNorm2d of a backbone without pretrained weights → a CheckpointBatchNorm2d
    with its values; returns how many. Policies with pretrained backbones or none are left as they are."""
    if getattr(policy.config, "pretrained_backbone_weights", "") is not None:
        return 0
    backbone = getattr(getattr(policy, "model", None), "backbone", None)
    if backbone is None:
        return 0
    swapped = 0
    for parent in list(backbone.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, FrozenBatchNorm2d):
                norm = CheckpointBatchNorm2d(child.weight.shape[0], eps=child.eps).to(child.weight.device)
                with torch.no_grad():
                    for key in FROZEN_TENSORS:
                        getattr(norm, key).copy_(getattr(child, key))
                setattr(parent, name, norm)
                swapped += 1
    return swapped
