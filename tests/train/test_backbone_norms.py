"""A from-scratch ACT backbone trains its batch norms, and the checkpoint stays stock LeRobot ACT."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("lerobot")

from lerobot.configs.types import FeatureType, PolicyFeature  # noqa: E402
from lerobot.policies.act import ACTConfig, ACTPolicy  # noqa: E402
from torchvision.ops.misc import FrozenBatchNorm2d  # noqa: E402

from joshua.train.finetune.norms import FROZEN_TENSORS, CheckpointBatchNorm2d, train_backbone_norms  # noqa: E402

HW = (3, 32, 32)


def tiny_act(**fields) -> ACTPolicy:
    config = ACTConfig(
        device="cpu", chunk_size=4, n_action_steps=4, dim_model=16, n_heads=2, dim_feedforward=32,
        n_encoder_layers=1, n_decoder_layers=1, latent_dim=4, **fields,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (3,)),
                        "observation.images.front": PolicyFeature(FeatureType.VISUAL, HW)},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (3,))},
    )
    return ACTPolicy(config)


def batch(seed: int, size: int = 4) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {"observation.state": torch.randn(size, 3, generator=g),
            "observation.images.front": torch.rand(size, *HW, generator=g) * 3 - 1,
            "action": torch.randn(size, 4, 3, generator=g), "action_is_pad": torch.zeros(size, 4, dtype=torch.bool)}


def norms(policy: ACTPolicy) -> list:
    return [m for m in policy.model.backbone.modules() if isinstance(m, (FrozenBatchNorm2d, torch.nn.BatchNorm2d))]


def test_from_scratch_norms_learn_and_load_back_into_stock_act(tmp_path):
    torch.manual_seed(0)
    policy = tiny_act(pretrained_backbone_weights=None)
    frozen = norms(policy)
    assert frozen and all(isinstance(m, FrozenBatchNorm2d) for m in frozen)   # what LeRobot builds

    assert train_backbone_norms(policy) == len(frozen) == 20   # ResNet18: bn1 + 2 per block × 8 + 3 downsamples
    trained = norms(policy)
    assert all(type(m) is CheckpointBatchNorm2d for m in trained)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-2)
    assert {id(m.weight) for m in trained} <= {id(p) for g in optimizer.param_groups for p in g["params"]}
    policy.train()
    for step in range(3):
        loss, _ = policy.forward(batch(step))
        loss.backward()
        optimizer.step()
        optimizer.zero_grad()
    assert all(not torch.allclose(m.running_var, torch.ones_like(m.running_var)) for m in trained)
    assert any(not torch.allclose(m.weight, torch.ones_like(m.weight)) for m in trained)

    policy.save_pretrained(tmp_path)
    stock = ACTPolicy.from_pretrained(tmp_path)   # stock LeRobot: FrozenBatchNorm2d, strict keys
    loaded = norms(stock)
    assert all(type(m) is FrozenBatchNorm2d for m in loaded)
    for ours, theirs in zip(trained, loaded, strict=True):
        for key in FROZEN_TENSORS:
            assert torch.equal(getattr(ours, key).detach(), getattr(theirs, key))
    policy.eval()
    stock.eval()
    observation = {k: v for k, v in batch(9, 2).items() if k.startswith("observation")}
    with torch.no_grad():
        torch.testing.assert_close(stock.predict_action_chunk(observation), policy.predict_action_chunk(observation))


def test_a_resumed_checkpoint_keeps_its_trained_statistics(tmp_path):
    torch.manual_seed(0)
    policy = tiny_act(pretrained_backbone_weights=None)
    train_backbone_norms(policy)
    policy.train()
    policy.forward(batch(0))
    policy.save_pretrained(tmp_path)

    again = ACTPolicy.from_pretrained(tmp_path)   # how a resume or a fine-tune builds it
    assert train_backbone_norms(again) == 20
    for ours, theirs in zip(norms(policy), norms(again), strict=True):
        assert torch.equal(ours.running_mean, theirs.running_mean)
        assert torch.equal(ours.running_var, theirs.running_var)


def test_pretrained_backbones_keep_lerobots_frozen_norms():
    policy = tiny_act(pretrained_backbone_weights=None)
    policy.config.pretrained_backbone_weights = "ResNet18_Weights.IMAGENET1K_V1"   # as loaded (no download here)
    assert train_backbone_norms(policy) == 0
    assert all(type(m) is FrozenBatchNorm2d for m in norms(policy))
