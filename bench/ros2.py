"""ROS 2 interop: export and import rates in messages per second.

Goal (issue 19): a flight log to a ROS 2 bag (`airobots export --format
ros2`, both storages) and a ROS 2 bag back to a flight log (`airobots
import`), reported as messages per second, median of `--repeat` runs.

- export: the golden `contact` flight (14 s, 8466 datagrams: every one raw
  and decoded plus the standard topics, about 31k bag messages), mcap and
  sqlite3 storage; the rate counts bag messages written;
- import: a bag of `--poses` PoseStamped samples on /mocap/pose (written
  here with rosbags) into a flight log, mcap and sqlite3; the rate counts
  bag messages read.

Run: .venv/bin/python bench/ros2.py [--repeat N] [--poses N]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from airobots.recorder.exporters.ros2 import export_ros2
from airobots.recorder.importers import import_file

GOLDEN = Path(__file__).resolve().parents[1] / "tests" / "golden" / "contact.mcap"


def write_pose_bag(path: Path, n: int, storage: StoragePlugin) -> None:
    """`n` PoseStamped of a circle at 100 Hz on /mocap/pose."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    with Writer(path, version=9, storage_plugin=storage) as writer:
        conn = writer.add_connection(
            "/mocap/pose", "geometry_msgs/msg/PoseStamped", typestore=store
        )
        for k in range(n):
            ns = 1_700_000_000_000_000_000 + k * 10_000_000
            a = 2 * math.pi * k / 300
            msg = t["geometry_msgs/msg/PoseStamped"](
                header=t["std_msgs/msg/Header"](
                    stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                    frame_id="map",
                ),
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=math.cos(a), y=math.sin(a), z=1.5),
                    orientation=t["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=math.sin(a / 2), w=math.cos(a / 2)
                    ),
                ),
            )
            writer.write(conn, ns, store.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--poses", type=int, default=20_000)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for storage in ("mcap", "sqlite3"):
            rates, messages = [], 0
            for i in range(args.repeat):
                report = export_ros2(GOLDEN, root / f"export_{storage}_{i}", storage)
                messages = report.messages
                rates.append(report.messages / report.seconds)
            print(
                f"export {storage:7s}: {messages} messages from {report.datagrams} datagrams, "
                f"median {statistics.median(rates):,.0f} msg/s (min {min(rates):,.0f})"
            )
        for storage, plugin in (("mcap", StoragePlugin.MCAP), ("sqlite3", StoragePlugin.SQLITE3)):
            bag = root / f"poses_{storage}"
            write_pose_bag(bag, args.poses, plugin)
            rates = []
            for i in range(args.repeat):
                started = time.perf_counter()
                report, _ = import_file(bag, root / f"import_{storage}_{i}.mcap")
                rates.append(report.frames_read / (time.perf_counter() - started))
            print(
                f"import {storage:7s}: {args.poses} PoseStamped -> POSE, "
                f"median {statistics.median(rates):,.0f} msg/s (min {min(rates):,.0f})"
            )


if __name__ == "__main__":
    main()
