"""Raster stream throughput: the codec on its own, and the driver on a link paced at its baud rate.

1. Decoding: :class:`drivers.protocol.FrameDecoder` (numpy records) beside a plain per-record
   ``struct`` decoder of the same frames, in points/s, and their ratio. The host must decode
   much faster than the fastest link delivers (18,028 points/s at 921600 baud).
2. Link-bound raster: ``SerialScannerDriver`` on the emulator with ``realtime=1`` (bytes
   paced at the line rate) in continuous serpentine mode at 115200 and 921600 baud, beside
   the rate docs/protocol.md section 9 predicts for the same row length. The in-process
   emulator ray-casts a row before pacing it out, so at high rates it, not the link or the
   driver, sets the pace.

    .venv/bin/python benchmarks/bench_wire.py [--rows 200] [--repeat 5] [--skip-link]
"""

from __future__ import annotations

import argparse
import struct
import time

import numpy as np

from drivers import protocol as p


def _stream(rows: int, cols: int, rng: np.random.Generator) -> bytes:
    frames = []
    for row in range(rows):
        frames.append(
            p.encode_frame(
                p.sample_frame(
                    row,
                    1,
                    row,
                    0,
                    row,
                    0,
                    10,
                    rng.integers(0, p.MAX_RANGE_UNITS, cols),
                    rng.integers(0, 256, cols),
                    np.ones(cols, dtype=np.uint8),
                )
            )
        )
    return b"".join(frames)


def _reference_decode(data: bytes) -> int:
    """A straightforward decoder: struct per header and per record, same CRC."""
    points, i = 0, 0
    while i + 6 <= len(data):
        if data[i] != p.START_BYTE:
            i += 1
            continue
        _, length, _, _ = struct.unpack_from("<BHBH", data, i)
        end = i + 6 + length
        if p.crc16_xmodem(data[i:end]) != struct.unpack_from("<H", data, end)[0]:
            i += 1
            continue
        count = struct.unpack_from("<H", data, i + 12)[0]
        for k in range(count):
            offset = i + 26 + 5 * k
            r0, r1, r2, _strength, _flags = struct.unpack_from("<5B", data, offset)
            _range = r0 | r1 << 8 | r2 << 16
            points += 1
        i = end + 2
    return points


def bench_codec(rows: int, repeat: int) -> None:
    """Print decode rates of both decoders."""
    data = _stream(rows, p.MAX_SAMPLES_PER_FRAME, np.random.default_rng(0))
    n = rows * p.MAX_SAMPLES_PER_FRAME
    ours = ref = float("inf")
    for _ in range(repeat):  # best of several: the machine is shared
        t0 = time.perf_counter()
        frames = p.FrameDecoder().decode(data)
        ours = min(ours, time.perf_counter() - t0)
        t0 = time.perf_counter()
        counted = _reference_decode(data)
        ref = min(ref, time.perf_counter() - t0)
    got = sum(f.count for f in frames if isinstance(f, p.SampleFrame))
    if got != n or counted != n:
        raise SystemExit(f"decoders disagree: {got} / {counted} of {n}")
    print(f"decode {n} points in {len(data)} bytes ({rows} frames of 250)")
    print(f"  FrameDecoder (numpy records): {n / ours:12,.0f} points/s")
    print(f"  per-record struct reference:  {n / ref:12,.0f} points/s")
    fastest = p.points_per_second(921600, 250)
    print(f"  ratio: {ref / ours:.1f}x; fastest link (921600 baud): {fastest:,.0f} points/s")


def bench_link() -> None:
    """Print link-paced raster rates on the emulator beside the documented prediction."""
    from drivers.serial_driver import SerialScannerDriver
    from selscan.windows import ScanWindow
    from sim_device.urlhandler import register_url_handler

    register_url_handler()
    window = ScanWindow.square((-10.0, 10.0), (-1.0, 1.0), 0.06)
    mode = p.RasterMode.CONTINUOUS | p.RasterMode.SERPENTINE
    cols = window.n_cols
    frames_per_row = -(-cols // p.MAX_SAMPLES_PER_FRAME)
    row_bytes = frames_per_row * (p.FRAME_OVERHEAD + p.SAMPLE_HEADER.size) + p.RECORD_SIZE * cols
    print(f"link-paced raster, {window.n_rows} rows x {cols} columns, continuous serpentine")
    for baud in (115200, 921600):
        link_baud = None if baud == 115200 else baud
        url = "scansim://?scene=door&noise=0&realtime=1"
        with SerialScannerDriver(url, mode=mode, link_baud=link_baud) as driver:
            t0 = time.perf_counter()
            n = sum(len(b) for b in driver.raster(window))
            wall = time.perf_counter() - t0
        predicted = baud / 10 * cols / row_bytes
        print(
            f"  {baud:>7} baud: {n / wall:8,.0f} points/s measured, {predicted:8,.0f} predicted "
            f"({100 * n / wall / predicted:.0f} %)"
        )


def main() -> None:
    """Run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--skip-link", action="store_true")
    args = parser.parse_args()
    bench_codec(args.rows, args.repeat)
    if not args.skip_link:
        bench_link()


if __name__ == "__main__":
    main()
