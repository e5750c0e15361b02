#!/usr/bin/env python
"""SmolVLA latency per action chunk: LeRobot's stock inference vs joshua's SmolVLAModel, one run.

Builds the full-size architecture locally (SmolVLM2-500M backbone config written from its public
values, 16 VLM layers, chunk 50, 10 flow-matching steps, 2 cameras, random weights; see
joshua/tools/tiny_smolvla.py), saves it as lerobot-train would, and then, from that one checkpoint:

- stock: `SmolVLAPolicy.from_pretrained` + `make_pre_post_processors`, each cycle
  `prepare_observation_for_inference` → preprocessor → `predict_action_chunk` → postprocessor
  (LeRobot's documented inference path, float32, TF32 off: the numerical reference);
- ours: `SmolVLAModel.forward`'s four steps (handle_input → preprocess_input → inference →
  postprocess_output) in several settings (float32/bfloat16, eager/CUDA graph, torch.compile).

Every variant sees the same observations and the same noise; it reports p50/p99 latency per chunk
(observation numpy in → action chunk numpy out) and of the sampling step alone, peak GPU memory,
and the deviation of its actions from stock float32. Results: JSON + a Markdown table in --out.

GPU:  python bench/smolvla_latency.py --out $OUT
CPU smoke test (seconds): python bench/smolvla_latency.py --size tiny --device cpu --iters 3
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import logging
import os
import platform
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

log = logging.getLogger("bench.smolvla")

CAMERAS = ("camera1", "camera2")
STATE_DIM = ACTION_DIM = 7
# name → SmolVLAParams fields for our model (stock is separate); compile variants run last.
VARIANTS: dict[str, dict[str, Any]] = {
    "ours-fp32-eager": {"dtype": "float32", "eager": True},
    "ours-fp32-graph": {"dtype": "float32"},
    "ours-tf32-graph": {"dtype": "tf32"},
    "ours-bf16-eager": {"dtype": "bfloat16", "eager": True},
    "ours-bf16-graph": {"dtype": "bfloat16"},
    "ours-bf16-compile-graph": {"dtype": "bfloat16", "compile": True},
}


def set_tf32(enabled: bool) -> None:
    import torch

    torch.backends.cuda.matmul.allow_tf32 = enabled
    torch.backends.cudnn.allow_tf32 = enabled


def sync(device: str) -> None:
    import torch

    if device.startswith("cuda"):
        torch.cuda.synchronize()


@contextlib.contextmanager
def time_limit(seconds: int) -> Iterator[None]:
    """Raise TimeoutError in the main thread after `seconds` (0 = no limit)."""
    if not seconds:
        yield
        return

    def _raise(signum, frame):
        raise TimeoutError(f"variant exceeded its {seconds} s limit")

    previous = signal.signal(signal.SIGALRM, _raise)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def make_observations(count: int, image_hw: tuple[int, int], task: str, seed: int):
    from joshua.models import Observation

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        images = {cam: rng.integers(0, 256, size=(*image_hw, 3), dtype=np.uint8) for cam in CAMERAS}
        out.append(
            Observation(
                images=images,
                joint_names=[f"j{i}" for i in range(STATE_DIM)],
                joint_positions=rng.uniform(-1, 1, STATE_DIM),
                task=task,
            )
        )
    return out


class Stock:
    """LeRobot's documented path: prepare_observation_for_inference → preprocess → policy → postprocess."""

    def __init__(self, checkpoint: Path, device: str):
        import torch
        from lerobot.configs import PreTrainedConfig
        from lerobot.policies import make_pre_post_processors
        from lerobot.policies.smolvla import SmolVLAPolicy

        config = PreTrainedConfig.from_pretrained(checkpoint)
        config.device = device
        self.policy = SmolVLAPolicy.from_pretrained(checkpoint, config=config).to(device).eval()
        self.pre, self.post = make_pre_post_processors(
            config,
            pretrained_path=str(checkpoint),
            preprocessor_overrides={"device_processor": {"device": device}},
        )
        self.device = torch.device(device)

    def prepare(self, obs) -> Any:
        from lerobot.policies.utils import prepare_observation_for_inference

        raw = {f"observation.images.{cam}": img for cam, img in obs.images.items()}
        raw["observation.state"] = np.asarray(obs.joint_positions, dtype=np.float32)
        frame = prepare_observation_for_inference(raw, self.device, obs.task, "")
        return self.pre(frame)

    def infer(self, batch: Any, noise) -> Any:
        return self.policy.predict_action_chunk(batch, noise=noise)

    def finish(self, raw) -> np.ndarray:
        return self.post(raw)[0].numpy().astype(np.float64)


class Ours:
    """joshua's SmolVLAModel, its four ModelBase steps timed apart (noise injected for equal inputs)."""

    def __init__(self, checkpoint: Path, device: str, params: dict[str, Any]):
        from joshua.config.compile import dict_to_message
        from joshua.models import ModelConfig, build_model

        fields = {
            "type": "SMOL_VLA",
            "checkpoint": str(checkpoint),
            "device": device,
            "action_dim": ACTION_DIM,
        }
        self.model = build_model(dict_to_message({**fields, "smolvla": params}, ModelConfig()))

    def prepare(self, obs) -> Any:
        return self.model.preprocess_input(self.model.handle_input(obs))

    def infer(self, processed: Any, noise) -> Any:
        processed["noise"] = noise
        return self.model.inference(processed)

    def finish(self, raw) -> np.ndarray:
        return self.model.postprocess_output(raw)["action_chunk"]

    def close(self) -> None:
        self.model.close()


def measure(
    runner: Any, observations: list, noises: list, warmup: int, iters: int, device: str
) -> dict[str, Any]:
    """Latency per chunk: end to end (numpy in → numpy out) and of the sampling step alone."""
    total, core = [], []
    for i in range(warmup + iters):
        obs = observations[i % len(observations)]
        noise = noises[i % len(noises)]
        sync(device)
        t0 = time.perf_counter()
        prepared = runner.prepare(obs)
        sync(device)
        t1 = time.perf_counter()
        raw = runner.infer(prepared, noise)
        sync(device)
        t2 = time.perf_counter()
        runner.finish(raw)
        t3 = time.perf_counter()
        if i >= warmup:
            total.append(t3 - t0)
            core.append(t2 - t1)
    ms = lambda xs, q: float(np.percentile(np.asarray(xs) * 1e3, q))  # noqa: E731
    return {
        "p50_ms": ms(total, 50),
        "p99_ms": ms(total, 99),
        "mean_ms": float(np.mean(total) * 1e3),
        "sample_p50_ms": ms(core, 50),
        "sample_p99_ms": ms(core, 99),
        "iters": iters,
    }


def reference_outputs(runner: Any, obs, noise) -> tuple[np.ndarray, np.ndarray]:
    """(normalised chunk, unnormalised chunk) for one observation and noise."""
    prepared = runner.prepare(obs)
    raw = runner.infer(prepared, noise.clone())
    normalised = raw[0].detach().float().cpu().numpy().astype(np.float64)
    return normalised, runner.finish(raw)


def deviation(
    ref: tuple[np.ndarray, np.ndarray], out: tuple[np.ndarray, np.ndarray], noise: np.ndarray
) -> dict:
    ref_norm, ref_act = ref
    out_norm, out_act = out
    displacement = ref_norm - noise[: ref_norm.shape[0], : ref_norm.shape[1]]
    return {
        "rel_l2_actions": float(np.linalg.norm(out_act - ref_act) / np.linalg.norm(ref_act)),
        "rel_l2_flow_displacement": float(np.linalg.norm(out_norm - ref_norm) / np.linalg.norm(displacement)),
        "max_abs_actions": float(np.max(np.abs(out_act - ref_act))),
    }


def gpu_memory(device: str) -> dict[str, float]:
    import torch

    if not device.startswith("cuda"):
        return {}
    return {
        "peak_allocated_mib": torch.cuda.max_memory_allocated() / 2**20,
        "peak_reserved_mib": torch.cuda.max_memory_reserved() / 2**20,
    }


def environment(device: str) -> dict[str, Any]:
    import lerobot
    import torch
    import transformers

    env = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "transformers": transformers.__version__,
        "lerobot": getattr(lerobot, "__version__", "?"),
        "device": device,
    }
    if device.startswith("cuda"):
        props = torch.cuda.get_device_properties(0)
        env.update(
            gpu=props.name, gpu_memory_gib=round(props.total_memory / 2**30, 1), cuda=torch.version.cuda
        )
    return env


def write(out_dir: Path, results: dict[str, Any]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "smolvla_bench.json").write_text(json.dumps(results, indent=2))
    (out_dir / "smolvla_bench.md").write_text(markdown(results))


def markdown(results: dict[str, Any]) -> str:
    env = results["environment"]
    lines = [
        f"SmolVLA chunk latency — {env.get('gpu', env['device'])}, {env['date_utc']} UTC, torch {env['torch']}, "
        f"transformers {env['transformers']}, lerobot {env['lerobot']}",
        "",
        "| variant | p50 ms | p99 ms | sample p50 ms | speed-up p50 | peak GPU MiB | rel L2 actions | rel L2 flow | max abs |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    stock = results["variants"].get("stock", {}).get("p50_ms")
    for name, row in results["variants"].items():
        if "error" in row:
            lines.append(f"| {name} | failed: {row['error'][:80]} | | | | | | | |")
            continue
        dev = row.get("deviation", {})
        speed = f"{stock / row['p50_ms']:.1f}×" if stock else ""
        lines.append(
            f"| {name} | {row['p50_ms']:.1f} | {row['p99_ms']:.1f} | {row['sample_p50_ms']:.1f} | {speed} | "
            f"{row.get('peak_allocated_mib', float('nan')):.0f} | {dev.get('rel_l2_actions', 0):.1e} | "
            f"{dev.get('rel_l2_flow_displacement', 0):.1e} | {dev.get('max_abs_actions', 0):.1e} |"
        )
    return "\n".join(lines) + "\n"


def run_variant(
    name: str,
    make: Callable[[], Any],
    observations: list,
    noises: list,
    ref_noise,
    args: argparse.Namespace,
    reference: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray]]:
    import torch

    gc.collect()  # the previous variant's policy (module graphs hold reference cycles)
    if args.device.startswith("cuda"):
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()
    t0 = time.perf_counter()
    runner = make()
    load_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    outputs = reference_outputs(runner, observations[0], ref_noise)  # first call: capture / compile
    first_s = time.perf_counter() - t0
    row = measure(runner, observations, noises, args.warmup, args.iters, args.device)
    row.update(load_s=load_s, first_call_s=first_s, **gpu_memory(args.device))
    if reference is not None:
        row["deviation"] = deviation(reference, outputs, ref_noise[0].cpu().numpy().astype(np.float64))
    if hasattr(runner, "close"):
        runner.close()
    del runner
    log.info("%s: %s", name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()})
    return row, outputs


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="smolvlm2-500m", choices=("smolvlm2-500m", "tiny"))
    parser.add_argument("--device", default="cuda:0")
    parser.add_argument("--iters", type=int, default=50)
    parser.add_argument("--stock-iters", type=int, default=0, help="iterations for stock (default --iters)")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument(
        "--image-hw", default="480x640", help="camera image size HxW (resized to 512² inside)"
    )
    parser.add_argument("--task", default="pick up the red cube and place it in the bin")
    parser.add_argument("--variants", default=",".join(VARIANTS), help=f"comma list of {', '.join(VARIANTS)}")
    parser.add_argument("--variant-timeout", type=int, default=240, help="seconds per variant (0 = none)")
    parser.add_argument("--workdir", type=Path, default=None, help="where the checkpoint is built (temp dir)")
    parser.add_argument("--out", type=Path, default=Path(os.environ.get("OUT", "outputs/bench_smolvla")))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")

    import torch

    from joshua.tools.tiny_smolvla import make_checkpoint

    image_hw = tuple(int(v) for v in args.image_hw.lower().split("x"))
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="smolvla_bench_"))
    t0 = time.perf_counter()
    extra = {"head_std": None} if args.size != "tiny" else {}
    checkpoint = make_checkpoint(
        workdir, args.size, CAMERAS, STATE_DIM, ACTION_DIM, image_hw, seed=args.seed, **extra
    )
    build_s = time.perf_counter() - t0
    config = json.loads((checkpoint / "config.json").read_text())
    results: dict[str, Any] = {
        "environment": environment(args.device),
        "setup": {
            "size": args.size,
            "cameras": len(CAMERAS),
            "image_hw": image_hw,
            "resize_imgs_with_padding": config["resize_imgs_with_padding"],
            "chunk_size": config["chunk_size"],
            "n_action_steps": config["n_action_steps"],
            "num_steps": config["num_steps"],
            "num_vlm_layers": config["num_vlm_layers"],
            "task": args.task,
            "build_checkpoint_s": build_s,
            "iters": args.iters,
            "warmup": args.warmup,
        },
        "variants": {},
    }
    observations = make_observations(4, image_hw, args.task, args.seed)
    generator = torch.Generator(device=args.device).manual_seed(args.seed + 1)
    shape = (1, config["chunk_size"], config["max_action_dim"])
    noises = [torch.randn(shape, generator=generator, device=args.device) for _ in range(4)]
    ref_noise = torch.randn(shape, generator=generator, device=args.device)

    set_tf32(False)  # the reference is strict float32
    stock_args = argparse.Namespace(**{**vars(args), "iters": args.stock_iters or args.iters})
    try:
        row, reference = run_variant(
            "stock", lambda: Stock(checkpoint, args.device), observations, noises, ref_noise, stock_args, None
        )
        results["variants"]["stock"] = row
    except Exception as err:  # keep going: our variants still report latency
        log.exception("stock failed")
        results["variants"]["stock"] = {"error": repr(err)}
        reference = None
    write(args.out, results)

    for name in [v for v in args.variants.split(",") if v]:
        if name not in VARIANTS:
            raise SystemExit(f"--variants: unknown {name!r}; known: {', '.join(VARIANTS)}")
        set_tf32(False)
        try:
            with time_limit(args.variant_timeout):
                row, _ = run_variant(
                    name,
                    lambda n=name: Ours(checkpoint, args.device, VARIANTS[n]),
                    observations,
                    noises,
                    ref_noise,
                    args,
                    reference,
                )
            results["variants"][name] = row
        except Exception as err:
            log.exception("%s failed", name)
            results["variants"][name] = {"error": repr(err)}
        write(args.out, results)
    set_tf32(False)

    stock = results["variants"].get("stock", {}).get("p50_ms")
    fps = 30.0
    for row in results["variants"].values():
        if "p50_ms" in row:
            steps = config["n_action_steps"]
            row["amortised_per_action_ms"] = row["p50_ms"] / steps
            row["chunk_period_s_at_30hz"] = steps / fps
            row["fits_one_30hz_cycle_p99"] = row["p99_ms"] <= 1e3 / fps
            if stock:
                row["speedup_p50_vs_stock"] = stock / row["p50_ms"]
    write(args.out, results)
    print(markdown(results))
    return results


if __name__ == "__main__":
    main()
