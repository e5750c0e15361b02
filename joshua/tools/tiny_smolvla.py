"""Build SmolVLA checkpoints offline: a SmolVLM-architecture backbone folder and a random-weight policy.

Nothing here touches a model hub. `write_backbone` writes what `SmolVLAPolicy` reads from
`vlm_model_name` (config.json, a small byte-level BPE tokenizer with SmolVLM's special image tokens,
tokenizer and image-processor configs); `build_policy` makes a `SmolVLAPolicy` with random weights on
it; `save_like_lerobot_train` writes the policy, its processors (with dataset stats) and a
train_config.json into a `pretrained_model/` folder laid out as `lerobot-train` writes its checkpoints
(`lerobot.common.train_utils.save_checkpoint`). `make_checkpoint` does all three.

Two backbone sizes:
- "tiny": a few hundred thousand parameters; CPU tests run a whole chunk in well under a second.
- "smolvlm2-500m": the architecture of HuggingFaceTB/SmolVLM2-500M-Video-Instruct, written from its
  published config (SmolLM2-360M text tower: hidden 960, 32 layers, 15 heads, 5 KV heads, head_dim 64,
  MLP 2560, vocab 49280; SigLIP-B/16 vision tower at 512 px: hidden 768, 12 layers, 12 heads, MLP 3072;
  pixel-shuffle scale factor 4; see the model card and the SmolVLA paper, arXiv:2506.01844). Weights are
  random; it is for latency benches, not for acting.

Facts the layout depends on (checked with lerobot 0.6.1 / transformers 5.5, notes/smolvla-offline.md):
the tokenizer must carry `<|im_start|>`, `<end_of_utterance>`, `<|im_end|>`, `<unk>`,
`<fake_token_around_image>`, `<image>`, `<global-img>`, `<video>` and `<row_r_col_c>` (r, c in 1..6);
tokenizer_config.json names `fake_image_token` / `global_image_token` under `extra_special_tokens`;
`preprocessor_config.json` may be `{}`; the text config's `pad_token_id` must be a valid id.

Run `python -m joshua.tools.tiny_smolvla OUT_DIR` to write a tiny checkpoint to OUT_DIR.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

# SmolVLM's special tokens (the ones SmolVLMProcessor and SmolVLA look up by name).
SPECIAL_TOKENS = [
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<end_of_utterance>",
    "<unk>",
    "<fake_token_around_image>",
    "<image>",
    "<global-img>",
    "<video>",
] + [f"<row_{r}_col_{c}>" for r in range(1, 7) for c in range(1, 7)]

# Sentences the tiny BPE is trained on: robot-task vocabulary, so task strings tokenise into words.
_CORPUS = [
    "pick up the red cube and place it in the bin",
    "push the blue block to the left of the green block",
    "open the drawer and put the cup inside",
    "move the arm to the target position and hold still",
    "grasp the object on the table then lift it up",
    "stack the yellow cube on top of the orange cube",
    "close the gripper slowly, rotate the wrist, release",
    "0 1 2 3 4 5 6 7 8 9 a b c d e f g h i j k l m n o p q r s t u v w x y z .,;:!?-_/",
]

# The public architecture values of SmolVLM2-500M-Video-Instruct (text = SmolLM2-360M, vision = SigLIP-B/16).
SMOLVLM2_500M_TEXT = {
    "model_type": "llama",
    "hidden_size": 960,
    "intermediate_size": 2560,
    "num_hidden_layers": 32,
    "num_attention_heads": 15,
    "num_key_value_heads": 5,
    "head_dim": 64,
    "max_position_embeddings": 8192,
    "rms_norm_eps": 1e-5,
    "rope_theta": 100000.0,
    "vocab_size": 49280,
    "hidden_act": "silu",
    "tie_word_embeddings": False,
}
SMOLVLM2_500M_VISION = {
    "model_type": "smolvlm_vision",
    "hidden_size": 768,
    "intermediate_size": 3072,
    "num_hidden_layers": 12,
    "num_attention_heads": 12,
    "patch_size": 16,
    "image_size": 512,
    "hidden_act": "gelu_pytorch_tanh",
    "layer_norm_eps": 1e-6,
}
TINY_TEXT = {
    "model_type": "llama",
    "hidden_size": 64,
    "intermediate_size": 128,
    "num_hidden_layers": 4,
    "num_attention_heads": 4,
    "num_key_value_heads": 2,
    "head_dim": 16,
    "max_position_embeddings": 1024,
    "rms_norm_eps": 1e-5,
    "rope_theta": 100000.0,
    "hidden_act": "silu",
    "tie_word_embeddings": False,
}
TINY_VISION = {
    "model_type": "smolvlm_vision",
    "hidden_size": 32,
    "intermediate_size": 64,
    "num_hidden_layers": 1,
    "num_attention_heads": 2,
    "patch_size": 16,
    "image_size": 128,
    "hidden_act": "gelu_pytorch_tanh",
    "layer_norm_eps": 1e-6,
}
BACKBONES = {"tiny": (TINY_TEXT, TINY_VISION), "smolvlm2-500m": (SMOLVLM2_500M_TEXT, SMOLVLM2_500M_VISION)}


def _train_tokenizer(vocab_size: int = 400):
    """A byte-level BPE tokenizer with SmolVLM's special tokens (ids 0..len(SPECIAL_TOKENS)-1)."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

    tokenizer = Tokenizer(models.BPE(unk_token="<unk>"))
    tokenizer.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tokenizer.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        special_tokens=SPECIAL_TOKENS,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    tokenizer.train_from_iterator(_CORPUS, trainer=trainer)
    return tokenizer


def write_backbone(folder: str | Path, size: str = "tiny") -> Path:
    """Write a SmolVLM backbone folder (config + tokenizer + processor configs; no weights) and return it."""
    if size not in BACKBONES:
        raise ValueError(f"backbone size {size!r} is not known; allowed: {', '.join(BACKBONES)}")
    from transformers import PreTrainedTokenizerFast

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    text, vision = (dict(d) for d in BACKBONES[size])

    tokenizer = _train_tokenizer()
    fast = PreTrainedTokenizerFast(
        tokenizer_object=tokenizer,
        bos_token="<|im_start|>",
        eos_token="<end_of_utterance>",
        unk_token="<unk>",
        pad_token="<|im_end|>",
        extra_special_tokens={
            "fake_image_token": "<fake_token_around_image>",
            "global_image_token": "<global-img>",
            "image_token": "<image>",
        },
    )
    fast.save_pretrained(folder)
    ids = {tok: tokenizer.token_to_id(tok) for tok in SPECIAL_TOKENS}
    pad_id = ids["<|im_end|>"]
    text.setdefault("vocab_size", tokenizer.get_vocab_size())
    text.update(pad_token_id=pad_id, bos_token_id=ids["<|im_start|>"], eos_token_id=ids["<end_of_utterance>"])
    config = {
        "architectures": ["SmolVLMForConditionalGeneration"],
        "model_type": "smolvlm",
        "scale_factor": 4,
        "image_token_id": ids["<image>"],
        "pad_token_id": pad_id,
        "tie_word_embeddings": False,
        "use_cache": True,
        "text_config": text,
        "vision_config": vision,
    }
    (folder / "config.json").write_text(json.dumps(config, indent=2))
    (folder / "preprocessor_config.json").write_text("{}\n")
    log.info("wrote %s SmolVLM backbone to %s", size, folder)
    return folder


def policy_features(
    cameras: Sequence[str], state_dim: int, action_dim: int, image_hw: tuple[int, int]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """LeRobot input/output features: observation.images.<cam> (3,H,W), observation.state, action."""
    from lerobot.configs import FeatureType, PolicyFeature

    inputs = {
        f"observation.images.{cam}": PolicyFeature(type=FeatureType.VISUAL, shape=(3, *image_hw))
        for cam in cameras
    }
    inputs["observation.state"] = PolicyFeature(type=FeatureType.STATE, shape=(state_dim,))
    outputs = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,))}
    return inputs, outputs


def dataset_stats(
    cameras: Sequence[str], state_dim: int, action_dim: int, seed: int = 0
) -> dict[str, dict[str, np.ndarray]]:
    """Stats shaped like LeRobotDataset's meta/stats.json (mean/std/min/max per feature), deterministic."""
    rng = np.random.default_rng(seed)
    stats: dict[str, dict[str, np.ndarray]] = {}
    for cam in cameras:
        stats[f"observation.images.{cam}"] = {
            "mean": np.full((3, 1, 1), 0.45, np.float32),
            "std": np.full((3, 1, 1), 0.25, np.float32),
            "min": np.zeros((3, 1, 1), np.float32),
            "max": np.ones((3, 1, 1), np.float32),
        }
    for key, dim in (("observation.state", state_dim), ("action", action_dim)):
        mean = rng.uniform(-0.2, 0.2, dim).astype(np.float32)
        std = rng.uniform(0.2, 0.6, dim).astype(np.float32)
        stats[key] = {"mean": mean, "std": std, "min": mean - 3 * std, "max": mean + 3 * std}
    return stats


def build_policy(
    backbone: str | Path,
    cameras: Sequence[str] = ("camera1", "camera2"),
    state_dim: int = 7,
    action_dim: int = 7,
    image_hw: tuple[int, int] = (128, 128),
    seed: int = 0,
    head_std: float | None = 0.3,
    **overrides: Any,
):
    """A SmolVLAPolicy with random weights on the backbone folder (eval mode, CPU, float32).

    `overrides` go to SmolVLAConfig (chunk_size, num_steps, num_vlm_layers, resize_imgs_with_padding...).
    The tiny backbone defaults to 128 px images and all its 4 layers; the full one to SmolVLA's own
    values (16 VLM layers, chunk 50, 10 flow steps). `head_std` re-draws the state and action
    projections with that std, so a random policy's actions visibly depend on its inputs (None keeps
    PyTorch's default init).
    """
    import torch
    from lerobot.policies.smolvla import SmolVLAConfig, SmolVLAPolicy

    backbone = Path(backbone).resolve()
    vision = json.loads((backbone / "config.json").read_text())["vision_config"]
    side = int(vision["image_size"])
    inputs, outputs = policy_features(cameras, state_dim, action_dim, image_hw)
    settings: dict[str, Any] = {
        "vlm_model_name": str(backbone),
        "load_vlm_weights": False,
        "resize_imgs_with_padding": (side, side),
        "device": "cpu",
        "push_to_hub": False,
    }
    if side < 512:  # the tiny backbone: keep every one of its layers, short chunks for fast tests
        settings.update(
            num_vlm_layers=json.loads((backbone / "config.json").read_text())["text_config"][
                "num_hidden_layers"
            ]
        )
    settings.update(overrides)
    config = SmolVLAConfig(input_features=inputs, output_features=outputs, **settings)
    torch.manual_seed(seed)
    policy = SmolVLAPolicy(config)
    if head_std is not None:
        with torch.no_grad():
            generator = torch.Generator().manual_seed(seed)
            for module in (policy.model.action_out_proj, policy.model.state_proj):
                module.weight.normal_(0.0, head_std, generator=generator)
    return policy.eval()


def save_like_lerobot_train(
    policy,
    stats: dict[str, dict[str, np.ndarray]],
    pretrained_dir: str | Path,
    dataset_repo_id: str = "local/joshua_tiny",
) -> Path:
    """Write policy + processors (+ train_config.json) as lerobot-train's save_checkpoint does."""
    from lerobot.policies import make_pre_post_processors

    pretrained_dir = Path(pretrained_dir)
    pretrained_dir.mkdir(parents=True, exist_ok=True)
    preprocessor, postprocessor = make_pre_post_processors(policy.config, dataset_stats=stats)
    policy.save_pretrained(pretrained_dir)
    _save_train_config(policy.config, pretrained_dir, dataset_repo_id)
    preprocessor.save_pretrained(pretrained_dir)
    postprocessor.save_pretrained(pretrained_dir)
    log.info("saved SmolVLA checkpoint to %s", pretrained_dir)
    return pretrained_dir


def _save_train_config(policy_config, pretrained_dir: Path, dataset_repo_id: str) -> None:
    """train_config.json, as TrainPipelineConfig.save_pretrained writes it (best effort: the policy
    loads without it, but lerobot-train's resume and the fine-tuning issue read it)."""
    try:
        from lerobot.configs.default import DatasetConfig
        from lerobot.configs.train import TrainPipelineConfig

        train = TrainPipelineConfig(
            dataset=DatasetConfig(repo_id=dataset_repo_id),
            policy=policy_config,
            output_dir=pretrained_dir.parent,
        )
        train.save_pretrained(pretrained_dir)
    except Exception as err:  # the layout of TrainPipelineConfig moves between lerobot versions
        log.warning("train_config.json not written (%s); the policy and processors are", err)


def make_checkpoint(
    root: str | Path,
    size: str = "tiny",
    cameras: Sequence[str] = ("camera1", "camera2"),
    state_dim: int = 7,
    action_dim: int = 7,
    image_hw: tuple[int, int] = (128, 128),
    seed: int = 0,
    head_std: float | None = 0.3,
    **overrides: Any,
) -> Path:
    """root/backbone (SmolVLM folder) + root/pretrained_model (the checkpoint); returns the latter."""
    root = Path(root)
    backbone = write_backbone(root / "backbone", size)
    policy = build_policy(backbone, cameras, state_dim, action_dim, image_hw, seed, head_std, **overrides)
    stats = dataset_stats(cameras, state_dim, action_dim, seed)
    return save_like_lerobot_train(policy, stats, root / "pretrained_model")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--size", default="tiny", choices=sorted(BACKBONES))
    parser.add_argument("--cameras", default="camera1,camera2")
    parser.add_argument("--state-dim", type=int, default=7)
    parser.add_argument("--action-dim", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO)
    path = make_checkpoint(
        args.out_dir, args.size, args.cameras.split(","), args.state_dim, args.action_dim, seed=args.seed
    )
    print(path)


if __name__ == "__main__":
    main()
