#!/usr/bin/env python
"""Move a LeRobot checkpoint through a channel that takes only small files (the GPU machine returns
at most 16 MiB a file): `pack` writes the weights as fp16 safetensors in 15 MiB parts plus a tar of
the rest of pretrained_model/; `join` rebuilds a pretrained_model/ folder with fp32 weights.

    python scripts/checkpoint_parts.py pack <run>/checkpoints/last/pretrained_model $OUT [--check <dataset root>]
    python scripts/checkpoint_parts.py join <folder with the parts> <new run>/checkpoints/last/pretrained_model

fp16 keeps 11 significant bits; `--check` loads the policy twice (fp32 and fp16-rounded weights) and
prints the largest action difference over samples of the dataset, so the rounding is measured, not
assumed.
"""

from __future__ import annotations

import argparse
import json
import tarfile
from pathlib import Path

PART_BYTES = 15 * 2**20
WEIGHTS = "model.safetensors"


def pack(checkpoint: Path, out: Path, check: Path | None) -> None:
    from safetensors.torch import load_file, save_file

    out.mkdir(parents=True, exist_ok=True)
    weights = load_file(checkpoint / WEIGHTS)
    half = {k: v.half() if v.is_floating_point() else v for k, v in weights.items()}
    blob_path = out / "weights16.safetensors.tmp"
    save_file(half, blob_path)
    blob = blob_path.read_bytes()
    blob_path.unlink()
    for i in range(0, len(blob), PART_BYTES):
        (out / f"weights16.part{i // PART_BYTES:02d}").write_bytes(blob[i:i + PART_BYTES])
    with tarfile.open(out / "meta.tar", "w") as tar:
        for path in checkpoint.iterdir():
            if path.name != WEIGHTS:
                tar.add(path, arcname=path.name)
    print(f"{len(blob)} bytes of fp16 weights in {-(-len(blob) // PART_BYTES)} part(s) + meta.tar in {out}")
    if check is not None:
        print(json.dumps(rounding_error(checkpoint, weights, half, check)))


def rounding_error(checkpoint: Path, weights, half, dataset_root: Path, samples: int = 16) -> dict:
    import torch
    from lerobot.configs import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies import make_pre_post_processors
    from lerobot.policies.factory import get_policy_class

    config = PreTrainedConfig.from_pretrained(checkpoint)
    device = "cuda" if torch.cuda.is_available() else "cpu"
    policy = get_policy_class(config.type).from_pretrained(checkpoint).to(device).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    dataset = LeRobotDataset(f"local/{dataset_root.name}", root=dataset_root)
    worst = 0.0
    for index in range(0, len(dataset), max(1, len(dataset) // samples)):
        item = dataset[index]
        batch = pre({k: v.unsqueeze(0) if isinstance(v, torch.Tensor) else v for k, v in item.items()})
        actions = []
        with torch.no_grad():
            for state in (weights, half):
                policy.load_state_dict({k: v.float() for k, v in state.items()}, strict=False)
                actions.append(post(policy.predict_action_chunk(batch)))
        worst = max(worst, float((actions[0] - actions[1]).abs().max()))
    return {"fp16_max_action_difference": worst, "samples": samples}


def join(parts: Path, dest: Path) -> None:
    from safetensors.torch import load, save_file

    pieces = sorted(parts.glob("weights16.part*"))
    if not pieces:
        raise SystemExit(f"{parts}: no weights16.part* files")
    half = load(b"".join(p.read_bytes() for p in pieces))
    dest.mkdir(parents=True, exist_ok=True)
    save_file({k: v.float() if v.is_floating_point() else v for k, v in half.items()}, dest / WEIGHTS)
    with tarfile.open(parts / "meta.tar") as tar:
        tar.extractall(dest, filter="data")
    print(f"{dest}: {len(half)} tensors from {len(pieces)} part(s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("pack")
    p.add_argument("checkpoint", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--check", type=Path, default=None, help="a dataset root: measure the fp16 action difference")
    j = sub.add_parser("join")
    j.add_argument("parts", type=Path)
    j.add_argument("dest", type=Path)
    args = parser.parse_args()
    if args.command == "pack":
        pack(args.checkpoint, args.out, args.check)
    else:
        join(args.parts, args.dest)


if __name__ == "__main__":
    main()
