"""Codec speed: single-packet encodes and decodes per second, batch decodes per second.

Goals on the 2-core machine: >= 300,000 single decodes/s, >= 3,000,000 batch-decoded
packets/s. Prints medians over repeats.  Run: python bench/codecs.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

from airobots.codecs import (
    CInputs,
    Joystick,
    MState,
    PacketType,
    Pose,
    Wrench,
    decode,
    decode_batch,
)

SAMPLES = {
    "WRENCH": Wrench(0.1, -0.2, -17.6, 0.01, -0.02, 0.003, 8, 123456),
    "POSE": Pose(1.5, -2.0, -1.0, 0.01, -0.02, 1.57, 99),
    "MSTATE": MState(0.15, 0.0, 0.01, 0.0, 2.0, 0.01, 0.0, 5),
    "JOYSTICK": Joystick(512, 600, 512, 400, 8, 1234),
    "CINPUTS": CInputs(2048, 2100, 2000, 2048, 2048, 2048, 2048, 2048, 2300, 77),
}


def per_second(func, n: int, repeats: int) -> float:  # type: ignore[no-untyped-def]
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        func(n)
        rates.append(n / (time.perf_counter() - start))
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--single", type=int, default=200_000, help="packets per single-packet run")
    parser.add_argument("--batch", type=int, default=1_000_000, help="packets per batch run")
    args = parser.parse_args()
    print(f"{'packet':<10} {'encode/s':>12} {'decode/s':>12} {'batch decode/s':>16}")
    worst_decode = float("inf")
    worst_batch = float("inf")
    for name, packet in SAMPLES.items():
        data = packet.pack()

        def encode_n(n: int, packet=packet) -> None:  # type: ignore[no-untyped-def]
            for _ in range(n):
                packet.pack()

        def decode_n(n: int, data=data) -> None:  # type: ignore[no-untyped-def]
            for _ in range(n):
                decode(data)

        datagrams = [data] * args.batch

        def batch_n(n: int, datagrams=datagrams, name=name) -> None:  # type: ignore[no-untyped-def]
            decode_batch(PacketType[name], datagrams)

        enc = per_second(encode_n, args.single, args.repeats)
        dec = per_second(decode_n, args.single, args.repeats)
        bat = per_second(batch_n, args.batch, args.repeats)
        worst_decode = min(worst_decode, dec)
        worst_batch = min(worst_batch, bat)
        print(f"{name:<10} {enc:>12,.0f} {dec:>12,.0f} {bat:>16,.0f}")
    single_ok = "met" if worst_decode >= 3e5 else "MISSED"
    batch_ok = "met" if worst_batch >= 3e6 else "MISSED"
    print(f"slowest single decode: {worst_decode:,.0f}/s (goal 300,000: {single_ok})")
    print(f"slowest batch decode: {worst_batch:,.0f}/s (goal 3,000,000: {batch_ok})")


if __name__ == "__main__":
    main()
