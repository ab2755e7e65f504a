"""Raster stream throughput: the codec on its own, and the driver on a link paced at its baud rate.

1. Decoding: :class:`drivers.protocol.FrameDecoder` (numpy records) beside a plain per-record
   ``struct`` decoder of the same frames, in points/s, and their ratio. The host must decode
   much faster than the fastest link delivers (18,028 points/s at 921600 baud).
2. Link-paced raster: ``SerialScannerDriver`` on the emulator with ``realtime=1`` (device
   timing kept, bytes paced at the line rate) in continuous serpentine mode at 115200, 460800
   and 921600 baud, the pan speed set to its upper bound ``PU``. Beside the measured rate it
   prints what the head allows (points per device second: the sweep and the rangefinder's
   shot time) and what the link allows for the same row length (docs/protocol.md section 9),
   and names the one that sets the pace.

    .venv/bin/python benchmarks/bench_wire.py [--rows 200] [--repeat 5] [--skip-link]
        [--tilt-span 2.0]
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


_BENCH_HEAD = "wirebench"


def _pan_speed_to_upper_bound(url: str) -> int:
    """Set ``PS`` to ``PU`` on the shared emulated head behind ``url``; return the speed.

    At the factory ``PS`` (1000 positions/s) a continuous sweep is slower than any link, so
    the benchmark runs the head at its fastest allowed pan speed.
    """
    import serial

    with serial.serial_for_url(url, baudrate=115200, timeout=1.0) as port:

        def ask(text: str) -> str:
            port.write(f"{text} ".encode("ascii"))
            line = ""
            while not line.startswith(("*", "!")):  # skip the power-up banner
                raw = port.read_until(b"\r\n")
                if not raw:
                    raise SystemExit(f"{text}: no reply from {url}")
                line = raw.decode("ascii").strip()
            if line.startswith("!"):
                raise SystemExit(f"{text}: the head answered {line!r}")
            return line[1:].strip()

        upper = int(ask("PU"))
        ask(f"PS{upper}")
        return int(ask("PS"))


def bench_link(rows_deg: float) -> None:
    """Print link-paced raster rates on the emulator: what the head and the link allow.

    For each baud rate: the measured rate (points per wall second), the head's rate (points
    per device second: motion and the rangefinder's shot time) and the link's rate for the
    same row length (docs/protocol.md section 9); the lower of the two sets the pace.
    """
    from drivers.serial_driver import SerialScannerDriver
    from selscan.windows import ScanWindow
    from sim_device.urlhandler import register_url_handler
    from sim_device.urlhandler.protocol_scansim import release

    register_url_handler()
    window = ScanWindow.square((-10.0, 10.0), (-rows_deg / 2, rows_deg / 2), 0.06)
    mode = p.RasterMode.CONTINUOUS | p.RasterMode.SERPENTINE
    cols = window.n_cols
    frames_per_row = -(-cols // p.MAX_SAMPLES_PER_FRAME)
    records = p.RECORD_SIZE * cols
    payload = frames_per_row * p.SAMPLE_HEADER.size + records
    row_bytes = frames_per_row * p.FRAME_OVERHEAD + payload
    print(
        f"link-paced raster (realtime=1), {window.n_rows} rows x {cols} columns at 0.06 deg, "
        f"continuous serpentine; a row is {frames_per_row} SAMPLES frames, {row_bytes} bytes: "
        f"payload {100 * payload / row_bytes:.1f} %, "
        f"sample records {100 * records / row_bytes:.1f} %"
    )
    for baud in (115200, 460800, 921600):
        url = f"scansim://{_BENCH_HEAD}?scene=door&noise=0&realtime=1"
        try:
            speed = _pan_speed_to_upper_bound(url)
            link_baud = None if baud == 115200 else baud
            with SerialScannerDriver(url, mode=mode, link_baud=link_baud) as driver:
                clock0 = driver.device_seconds()
                t0 = time.perf_counter()
                n = sum(len(b) for b in driver.raster(window))
                wall = time.perf_counter() - t0
                device_s = driver.device_seconds() - clock0
        finally:
            release(_BENCH_HEAD)
        head = n / device_s
        link = baud / 10 * cols / row_bytes
        bound = "head" if head < link else "link"
        print(
            f"  {baud:>7} baud, PS={speed}: {n / wall:7,.0f} points/s measured; head allows "
            f"{head:7,.0f}, link {link:7,.0f}: the {bound} sets the rate "
            f"({100 * n / wall / min(head, link):.0f} % of it)"
        )


def main() -> None:
    """Run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--skip-link", action="store_true")
    parser.add_argument(
        "--tilt-span", type=float, default=2.0, help="tilt extent of the link runs, degrees"
    )
    args = parser.parse_args()
    bench_codec(args.rows, args.repeat)
    if not args.skip_link:
        bench_link(args.tilt_span)


if __name__ == "__main__":
    main()
