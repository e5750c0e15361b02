#!/usr/bin/env python
"""End-to-end ROS 2 latency of the inference node against a bare rclpy echo node (the floor).

    python bench/ros_latency.py --duration 60 --out outputs/bench_ros/latency.json
    python bench/ros_latency.py --duration 5 --rates 200 --payloads joints     # quick look

For each control rate (30, 100, 200 Hz) and payload (`joints`: a 7-joint JointState; `cameras`:
the same plus two 224×224 rgb8 Images per cycle), one after the other, in the same run:

* **echo** — a bare rclpy node (SingleThreadedExecutor, no decoding, no model): subscribes the same
  topics with the same QoS, and on each JointState publishes a 7-value Float64MultiArray reply and
  a std_msgs/Header trace carrying the JointState's stamp. Its round trip is the floor that
  Python rclpy + Fast DDS on this machine allow, written the way a plain rclpy node is written.
* **node** — `joshua.inference.run_node` with RandomNoise, ON_MESSAGE trigger on
  /joint_states (cameras required inputs in the `cameras` payload), enable_control on,
  publish_trace on: the real node, in its own process, as `infer.py` runs it.

The driver (this process) publishes the payload at the rate (every message stamped with its send
time; the images first, then the JointState that triggers the cycle) and receives the
Float64MultiArray actions and the trace headers. Both go out in order from one thread over
reliable QoS, so the k-th action pairs with the k-th trace; latency = action receipt − stamp of
the observation it was computed from. `missed` = observations sent in the measured window that
produced no action; `late` = actions that arrived more than one control period after their
observation. Each target runs `--warmup` seconds before the `--duration` seconds measured.

Results: a JSON file (--out) and a Markdown table on stdout (also written next to --out as .md).
The target: node p99 ≤ 1.3× echo p99, and 0 missed cycles at 200 Hz.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

JOINTS = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3", "gripper"]
CAMERA_TOPICS = {"front": "/bench/camera/front/image_raw", "wrist": "/bench/camera/wrist/image_raw"}
JOINT_TOPIC = "/bench/joint_states"
ACTION_TOPIC = "/bench/action_commands"
TRACE_TOPICS = {"node": "/joshua_inference/trace", "echo": "/bench_echo/trace"}
IMAGE_SIZE = 224
DEPTH = 1000  # reliable history of the action and trace topics, both ends


def _env() -> str | None:
    """ROS settings for this process and its children; returns the Fast DDS profile in use."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if "ROS_DOMAIN_ID" not in os.environ:
        os.environ["ROS_DOMAIN_ID"] = str(100 + os.getpid() % 100)
    from joshua.ros import transport

    return transport.configure()  # driver, echo and node alike: the transport the product runs on


# ---------------------------------------------------------------------------------------------
# Targets (run in their own process: --serve echo|node)
# ---------------------------------------------------------------------------------------------


def node_config(rate: float, payload: str, trigger_depth: int = 0):
    from joshua.config import finalize
    from joshua.proto import joshua_pb2

    config = joshua_pb2.SystemConfig(operation_mode=joshua_pb2.AI_INFERENCE)
    config.robot.name = "bench_arm"
    config.robot.joint_state_topic = JOINT_TOPIC
    for name in JOINTS:
        config.robot.joints.add(name=name, lower=-3.0, upper=3.0)
    model = config.ai.model
    model.type = joshua_pb2.RANDOM_NOISE
    model.trigger = joshua_pb2.ModelConfig.ON_MESSAGE
    model.trigger_topic = JOINT_TOPIC
    model.control_rate_hz = rate
    model.max_input_age_ms = 500.0
    model.enable_control = True
    model.output_topic = ACTION_TOPIC
    model.output_msg_type = "std_msgs/Float64MultiArray"
    model.output_qos.depth = DEPTH  # a long stall must not drop actions (the pairing counts them)
    model.random_noise.noise_lower_bound, model.random_noise.noise_upper_bound = -1.0, 1.0
    trigger = model.input_topics.add(name=JOINT_TOPIC, msg_type="sensor_msgs/JointState", required=True)
    trigger.qos.depth = trigger_depth  # 0 = the node's default (latest sample only)
    if payload == "cameras":
        for cam, topic in CAMERA_TOPICS.items():
            config.robot.cameras.add(
                name=cam, topic=topic, width=IMAGE_SIZE, height=IMAGE_SIZE, encoding="rgb8"
            )
            model.input_topics.add(name=topic, msg_type="sensor_msgs/Image", required=True, camera=cam)
    config.run.name = "bench_ros_latency"
    return finalize(config)


def serve_node(rate: float, payload: str, stats_out: str | None, trigger_depth: int = 0) -> int:
    import logging

    from joshua.inference import run_node

    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    stats = run_node(node_config(rate, payload, trigger_depth), publish_trace=True)
    if stats_out:
        Path(stats_out).write_text(json.dumps(stats.summary()))
    return 0


def serve_echo(payload: str, trigger_depth: int = 0) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Float64MultiArray, Header

    from joshua.proto import joshua_pb2
    from joshua.ros import qos as rosqos

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_echo", context=context)
    sensor = rosqos.input_qos(joshua_pb2.TopicConfig(msg_type="sensor_msgs/JointState"))
    trigger_qos = rosqos.input_qos(
        joshua_pb2.TopicConfig(msg_type="sensor_msgs/JointState", qos=joshua_pb2.QosConfig(depth=trigger_depth))
    )
    reply = node.create_publisher(
        Float64MultiArray, ACTION_TOPIC, rosqos.make_qos(None, best_effort=False, depth=DEPTH)
    )
    trace = node.create_publisher(Header, "~/trace", DEPTH)
    latest = {}
    zeros = [0.0] * len(JOINTS)

    def on_joints(msg) -> None:
        out = Float64MultiArray()
        out.data = zeros
        reply.publish(out)
        trace.publish(Header(stamp=msg.header.stamp))

    node.create_subscription(JointState, JOINT_TOPIC, on_joints, trigger_qos)
    if payload == "cameras":
        for name, topic in CAMERA_TOPICS.items():
            node.create_subscription(Image, topic, lambda m, n=name: latest.__setitem__(n, m), sensor)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    while not stop.is_set():
        stop.wait(0.1)
    executor.shutdown(timeout_sec=1.0)
    spinner.join(2.0)
    node.destroy_node()
    context.try_shutdown()
    return 0


# ---------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------


class Driver:
    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import Float64MultiArray, Header

        from joshua.ros import qos as rosqos

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bench_driver", context=self.context)
        sensor_pub = rosqos.sensor_publisher_qos(2)  # what the sim robot publishes with
        self.joint_pub = self.node.create_publisher(JointState, JOINT_TOPIC, sensor_pub)
        self.image_pubs = {
            n: self.node.create_publisher(Image, t, sensor_pub) for n, t in CAMERA_TOPICS.items()
        }
        self.lock = threading.Lock()
        self.actions: list[float] = []
        self.traces: list[tuple[float, float]] = []  # (observation stamp, receipt time)
        reliable = rosqos.make_qos(None, best_effort=False, depth=DEPTH)
        self.node.create_subscription(Float64MultiArray, ACTION_TOPIC, self._on_action, reliable)
        for topic in TRACE_TOPICS.values():
            self.node.create_subscription(Header, topic, self._on_trace, reliable)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()
        rng = np.random.default_rng(0)
        from joshua.ros import io as rosio

        self.rosio = rosio
        self.images = {
            n: rosio.array_to_image_msg(
                rng.integers(0, 256, (IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8), "rgb8"
            )
            for n in CAMERA_TOPICS
        }
        self.joint_msg = rosio.arrays_to_joint_state(
            JOINTS, np.zeros(len(JOINTS)), np.zeros(len(JOINTS)), np.zeros(len(JOINTS))
        )

    def _on_action(self, _msg) -> None:
        now = time.time()
        with self.lock:
            self.actions.append(now)

    def _on_trace(self, msg) -> None:
        now = time.time()
        with self.lock:
            self.traces.append((msg.stamp.sec + msg.stamp.nanosec * 1e-9, now))

    def reset(self) -> None:
        with self.lock:
            self.actions.clear()
            self.traces.clear()

    def wait_matched(self, payload: str, timeout_s: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ok = self.joint_pub.get_subscription_count() >= 1
            if payload == "cameras":
                ok = ok and all(p.get_subscription_count() >= 1 for p in self.image_pubs.values())
            ok = ok and self.node.count_publishers(ACTION_TOPIC) >= 1
            if ok:
                return True
            time.sleep(0.05)
        return False

    def publish(self, payload: str) -> float:
        stamp = time.time()
        ros_stamp = self.rosio.to_stamp(stamp)
        if payload == "cameras":
            for name, pub in self.image_pubs.items():
                msg = self.images[name]
                msg.header.stamp = ros_stamp
                pub.publish(msg)
        self.joint_msg.header.stamp = ros_stamp
        self.joint_pub.publish(self.joint_msg)
        return stamp

    def drive(self, rate: float, payload: str, seconds: float) -> list[float]:
        period = 1.0 / rate
        sent = []
        start = time.monotonic()
        i = 0
        while True:
            target = start + i * period
            if target - start >= seconds:
                break
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            sent.append(self.publish(payload))
            i += 1
        return sent

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.spinner.join(2.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def _cpu_seconds(pid: int) -> float:
    """user + system CPU time of a process so far (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def run_segment(
    driver: Driver,
    target: str,
    rate: float,
    payload: str,
    seconds: float,
    warmup: float,
    stats_file: Path,
    trigger_depth: int = 0,
) -> dict:
    """Start the target, warm up, measure `seconds`, stop it. Raw samples, not yet summarised."""
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--serve",
        target,
        "--rate",
        str(rate),
        "--payload",
        payload,
        "--trigger-depth",
        str(trigger_depth),
    ]
    if target == "node":
        cmd += ["--stats-out", str(stats_file)]
    proc = subprocess.Popen(cmd, cwd=ROOT)
    try:
        if not driver.wait_matched(payload):
            raise RuntimeError(f"{target} did not come up (rate {rate}, {payload})")
        driver.drive(rate, payload, warmup)
        time.sleep(0.2)
        driver.reset()
        load = os.getloadavg()[0]
        cpu0, t0 = _cpu_seconds(proc.pid), time.monotonic()
        sent = driver.drive(rate, payload, seconds)
        cpu1, t1 = _cpu_seconds(proc.pid), time.monotonic()
        time.sleep(max(0.5, 5 * (1.0 / rate)))
        with driver.lock:
            actions, traces = list(driver.actions), list(driver.traces)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    # The k-th action pairs with the k-th trace (same publisher thread, reliable, deep history).
    # Should the counts still differ, the trace's own arrival (one publish later) is the endpoint.
    aligned = len(actions) == len(traces)
    first, last = (sent[0] - 1e-6, sent[-1] + 1e-6) if sent else (0.0, 0.0)
    if aligned:
        pairs = [(a, stamp) for a, (stamp, _) in zip(actions, traces, strict=True) if first <= stamp <= last]
    else:
        pairs = [(arrival, stamp) for stamp, arrival in traces if first <= stamp <= last]
    stats = json.loads(stats_file.read_text()) if stats_file.exists() else None
    return {
        "sent": len(sent),
        "latencies_ms": [(a - t) * 1e3 for a, t in pairs],
        "aligned": aligned,
        "cpu_percent": 100.0 * (cpu1 - cpu0) / (t1 - t0),
        "load_1min": load,
        "node_stats": stats,
    }


def summarise(target: str, rate: float, payload: str, parts: list[dict], trigger_depth: int = 0) -> dict:
    lat = np.array([x for p in parts for x in p["latencies_ms"]])
    sent = sum(p["sent"] for p in parts)
    period_ms = 1e3 / rate
    result = {
        "target": target,
        "rate_hz": rate,
        "payload": payload,
        "trigger_depth": trigger_depth or 1,
        "segments": len(parts),
        "sent": sent,
        "paired": int(lat.size),
        "missed": sent - int(lat.size),
        "late": int(np.sum(lat > period_ms)) if lat.size else 0,
        "cpu_percent": round(float(np.mean([p["cpu_percent"] for p in parts])), 1),
        "load_1min": round(float(np.mean([p["load_1min"] for p in parts])), 2),
        "endpoint": "action" if all(p["aligned"] for p in parts) else "trace (action/trace counts differed)",
    }
    if lat.size:
        for q in (50, 95, 99):
            result[f"p{q}_ms"] = round(float(np.percentile(lat, q)), 3)
        result["max_ms"] = round(float(lat.max()), 3)
        result["mean_ms"] = round(float(lat.mean()), 3)
    stats = [p["node_stats"] for p in parts if p["node_stats"]]
    if stats:
        result["node_stats"] = stats
    return result


def measure_pair(
    driver: Driver,
    rate: float,
    payload: str,
    duration: float,
    warmup: float,
    tmp: Path,
    segments: int,
    targets: list[str],
    trigger_depth: int = 0,
) -> list[dict]:
    """echo and node alternate in `segments` slices of duration/segments each, so a change in the
    machine's background load hits both alike; each target gets `duration` seconds in total."""
    parts: dict[str, list[dict]] = {t: [] for t in targets}
    for k in range(segments):
        for target in targets:
            stats_file = tmp / f"{target}_{payload}_{int(rate)}_{trigger_depth}_{k}.json"
            parts[target].append(
                run_segment(driver, target, rate, payload, duration / segments, warmup, stats_file, trigger_depth)
            )
    return [summarise(t, rate, payload, parts[t], trigger_depth) for t in targets]


def markdown(results: list[dict], meta: dict) -> str:
    lines = [
        f"Run {meta['date']} on {meta['machine']}; {meta['duration_s']:g} s measured per row "
        f"({meta['segments']} alternating echo/node segments, each after {meta['warmup_s']:g} s warm-up); "
        f"1-min load average at start {meta['loadavg_start']}, at end {meta['loadavg_end']}.",
        "",
        "| rate | payload | depth | target | sent | missed | late (>1 period) | p50 ms | p95 ms | p99 ms | max ms | CPU % | load | p99 / echo p99 |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    echo = {(r["rate_hz"], r["payload"], r["trigger_depth"]): r for r in results if r["target"] == "echo"}
    for r in results:
        base = echo.get((r["rate_hz"], r["payload"], r["trigger_depth"]))
        ratio = ""
        if r["target"] != "echo" and base and base.get("p99_ms") and r.get("p99_ms"):
            ratio = f"{r['p99_ms'] / base['p99_ms']:.2f}×"
        lines.append(
            f"| {r['rate_hz']:g} Hz | {r['payload']} | {r['trigger_depth']} | {r['target']} | {r['sent']} | {r['missed']} | {r['late']} | "
            f"{r.get('p50_ms', '-')} | {r.get('p95_ms', '-')} | {r.get('p99_ms', '-')} | {r.get('max_ms', '-')} | "
            f"{r['cpu_percent']} | {r['load_1min']} | {ratio} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--duration", type=float, default=60.0, help="measured seconds per (rate, payload, target)"
    )
    parser.add_argument("--warmup", type=float, default=2.0, help="unmeasured seconds before each segment")
    parser.add_argument("--segments", type=int, default=4, help="alternating echo/node slices per row")
    parser.add_argument("--rates", default="30,100,200", help="comma-separated control rates (Hz)")
    parser.add_argument("--payloads", default="joints,cameras", help="joints, cameras")
    parser.add_argument("--targets", default="echo,node", help="echo, node")
    parser.add_argument(
        "--trigger-depths",
        default="1",
        help="history depth(s) of the triggering JointState subscription, both targets (1 = latest only)",
    )
    parser.add_argument(
        "--out", default="outputs/bench_ros/latency.json", help="JSON results (a .md table beside it)"
    )
    parser.add_argument("--serve", choices=["echo", "node"], help=argparse.SUPPRESS)
    parser.add_argument("--trigger-depth", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--rate", type=float, default=30.0, help=argparse.SUPPRESS)
    parser.add_argument("--payload", default="joints", help=argparse.SUPPRESS)
    parser.add_argument("--stats-out", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    profile = _env()
    if args.serve == "echo":
        return serve_echo(args.payload, args.trigger_depth)
    if args.serve == "node":
        return serve_node(args.rate, args.payload, args.stats_out, args.trigger_depth)

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / (out.stem + "_tmp")
    tmp.mkdir(exist_ok=True)
    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": f"{os.cpu_count()}-core {platform.machine()} ({platform.processor() or platform.platform()}), Python {platform.python_version()}",
        "loadavg_start": " ".join(f"{x:.2f}" for x in os.getloadavg()),
        "duration_s": args.duration,
        "warmup_s": args.warmup,
        "segments": args.segments,
        "rmw": os.environ.get("RMW_IMPLEMENTATION"),
        "fastdds_profile": profile,
        "ros_domain_id": os.environ.get("ROS_DOMAIN_ID"),
    }
    driver = Driver()
    results = []
    try:
        rows = [
            (payload, float(rate), int(depth))
            for depth in args.trigger_depths.split(",")
            for payload in args.payloads.split(",")
            for rate in args.rates.split(",")
        ]
        for payload, rate, depth in rows:
            pair = measure_pair(
                driver, rate, payload, args.duration, args.warmup, tmp, args.segments, args.targets.split(","), depth
            )
            for result in pair:
                results.append(result)
                print(json.dumps({k: v for k, v in result.items() if k != "node_stats"}), flush=True)
    finally:
        driver.close()
    meta["loadavg_end"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    out.write_text(json.dumps({"meta": meta, "results": results}, indent=2))
    table = markdown(results, meta)
    out.with_suffix(".md").write_text(table)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
