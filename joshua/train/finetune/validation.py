"""Held-out episodes scored the way training scores them and the way the robot would feel them:
`val/loss` is the policy's own training loss (no gradient), `val/action_mse` compares the action
chunk the policy samples (`predict_action_chunk`, unnormalised by the post-processor) with the
recorded actions at the same time steps, in the dataset's units."""

from __future__ import annotations

from typing import Any


def to_float_images(batch: dict[str, Any], camera_keys: list[str], device: str = "cpu") -> dict[str, Any]:
    """The dataset returns uint8 frames (LeRobot's return_uint8); policies take float in [0, 1].

    The frames go to `device` first (non-blocking from the loader's pinned memory) and are converted
    there: converting on the host would copy 4x the bytes from pageable memory, a copy that waits
    for the GPU to finish the previous step, so the host could no longer prepare a batch ahead."""
    import torch

    for key in camera_keys:
        if key in batch and batch[key].dtype == torch.uint8:
            frames = batch[key].to(device, non_blocking=True)
            batch[key] = frames.to(torch.float32) / 255.0
    return batch


def action_offset(policy_config) -> int:
    """Index of the current step in the action window (diffusion's window starts one step back)."""
    deltas = policy_config.action_delta_indices or [0]
    return list(deltas).index(0) if 0 in deltas else 0


def evaluate(policy, preprocessor, postprocessor, loader, camera_keys: list[str], max_batches: int,
             autocast, device: str = "cpu") -> dict[str, float]:
    """Mean validation loss and action MSE over `loader` (at most `max_batches`; 0 = all)."""
    import torch

    policy.eval()
    offset = action_offset(policy.config)
    loss_sum, sq_err, count, batches = 0.0, 0.0, 0, 0
    with torch.no_grad():
        for raw in loader:
            if max_batches and batches >= max_batches:
                break
            raw = to_float_images(raw, camera_keys, device)
            target = raw["action"].to(torch.float32)
            target = target if target.ndim == 3 else target[:, None]
            pad = raw.get("action_is_pad")
            batch = preprocessor(raw)
            with autocast():
                loss, _ = policy.forward(batch)
                chunk = policy.predict_action_chunk(batch)
            loss_sum += float(loss)
            predicted = postprocessor(chunk).to(torch.float32).cpu()
            steps = min(predicted.shape[1], target.shape[1] - offset)
            err = (predicted[:, :steps] - target[:, offset:offset + steps]).pow(2).mean(-1)
            valid = ~pad[:, offset:offset + steps] if pad is not None else torch.ones_like(err, dtype=torch.bool)
            sq_err += float(err[valid].sum())
            count += int(valid.sum())
            batches += 1
    policy.reset()  # predict_action_chunk may have filled observation queues
    policy.train()
    return {"val/loss": loss_sum / max(batches, 1), "val/action_mse": sq_err / max(count, 1)}
