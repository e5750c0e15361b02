#!/usr/bin/env python
"""RandomNoise forward latency (the foundation issue asks for < 1 ms per forward).

Usage: python bench/random_noise_latency.py [--iterations N] [--out FILE.json]
Peer: a bare `numpy.random.Generator.uniform` call of the same shape, timed in the same run, so the
figure is reported as a ratio to the floor rather than as a bare number.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from joshua.config.compose import compose_system_config
from joshua.models import Observation, build_model


def time_calls(fn, iterations: int) -> np.ndarray:
    for _ in range(100):  # warm-up
        fn()
    samples = np.empty(iterations)
    for i in range(iterations):
        start = time.perf_counter_ns()
        fn()
        samples[i] = (time.perf_counter_ns() - start) / 1e3
    return samples  # microseconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=20000)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    config = compose_system_config("infer")
    model = build_model(config.ai.model)
    observation = Observation()
    rng = np.random.default_rng(0)
    ours = time_calls(lambda: model.forward(observation), args.iterations)
    floor = time_calls(lambda: rng.uniform(-1.0, 1.0, size=model.action_dim), args.iterations)
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "iterations": args.iterations,
        "forward_us": {q: float(np.percentile(ours, p)) for q, p in (("p50", 50), ("p99", 99), ("max", 100))},
        "numpy_uniform_us": {q: float(np.percentile(floor, p)) for q, p in (("p50", 50), ("p99", 99))},
    }
    result["p50_ratio_vs_numpy"] = result["forward_us"]["p50"] / result["numpy_uniform_us"]["p50"]
    print(json.dumps(result, indent=2))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
