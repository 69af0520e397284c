"""The sans-I/O core alone, and the pymavlink baseline, in this process.

Each loop is timed with ``time.thread_time_ns`` (this thread's CPU time), best of a few runs,
on frames of the same stream the daemon is sent (``stream.py``).

The baseline is pymavlink packing the very messages the bridge sends for those frames at its
default rates (the Translator decides which: ATTITUDE, GLOBAL_POSITION_INT and VFR_HUD per frame,
GPS_RAW_INT and ALTITUDE at 5 Hz, SCALED_PRESSURE and the 1 Hz HEARTBEAT, SYS_STATUS and
SYSTEM_TIME from the ticks), measured three ways:

- ``pack``: ``msg.pack(mav)`` of messages already built, in a tight loop (warm caches);
- ``encode_pack``: building each message and packing it, what ``mav.<name>_send`` does without
  the write, in a tight loop;
- ``paced``: ``encode_pack`` at the daemon's rate (200 Hz), sleeping between frames as the
  daemon does, counting the thread's whole CPU time (the wake-ups too), in a process of its own
  that runs beside the daemon's 200 Hz step (``baseline.py``). A process that wakes 200 times a
  second pays for cold caches at every wake-up; this is the like-for-like baseline for the
  daemon's CPU per frame at 200 Hz, and the tight loops are for the high rates.
"""

from __future__ import annotations

import io
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from navbridge.bench.stream import FrameStream
from navbridge.config import Config, core_settings
from navbridge.core.translate import Translator
from navbridge.mavlink.dialect import Message, mavlink, message_of
from navbridge.nav.decoder import DecoderStats, FrameDecoder
from navbridge.nav.frames import NavFrame

UNIX_START = 1_700_000_000.0


def next_tick(translator: Translator, now: float) -> float:
    """When the daemon's scheduler ticks the translator next: at its next deadline."""
    due = translator.next_due(now)
    return math.inf if due is None else due


@dataclass
class CoreResult:
    frames: int
    messages_per_frame: float
    baseline_pack_us: float  # pymavlink, per frame, messages built already, tight loop
    baseline_encode_pack_us: float  # pymavlink, building and packing, tight loop
    decode_frames_per_s: float  # FrameDecoder on one big buffer
    decode_mb_per_s: float
    decode_feed_us: float  # one feed per frame, as at 200 Hz
    translate_us: float  # Translator.on_frame (+ its share of tick) per frame
    bridge_us: float  # Bridge.on_serial_data per frame: decode, translate, pack; no sockets
    bulk_frames_per_s: float | None  # navbridge decode's columnar path on a capture file
    bulk_mb_per_s: float | None
    bulk_csv_frames_per_s: float | None  # the whole `navbridge decode` to CSV
    bulk_note: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _best(fn: Callable[[], int], repeat: int) -> float:
    """The least CPU ns of ``repeat`` runs of ``fn`` (which returns its own count of items)."""
    best = float("inf")
    for _ in range(repeat):
        start = time.thread_time_ns()
        fn()
        best = min(best, time.thread_time_ns() - start)
    return best


def sent_messages(stream: FrameStream, count: int) -> list[list[Message]]:
    """For each of ``count`` frames, what the bridge sends for it at default rates, ticks
    included (each tick's messages counted with the frame before it)."""
    config = Config()
    translator = Translator(core_settings(config).translator, boot_time=0.0)
    stats = DecoderStats()
    per_frame: list[list[Message]] = []
    tick_at = 0.0
    for k in range(count):
        now = k / stream.rate
        out = translator.on_frame(stream.nav_frame(k), now, UNIX_START + now)
        if now >= tick_at:
            out += translator.tick(now, UNIX_START + now, True, stats).messages
            tick_at = next_tick(translator, now)
        per_frame.append(out)
    return per_frame


def _arguments(msg: Message) -> tuple[type, list[Any]]:
    if isinstance(msg, tuple):  # Fields
        return msg[0], list(msg[1])
    return type(msg), [getattr(msg, name) for name in msg.fieldnames]


def baselines(per_frame: list[list[Message]], repeat: int) -> tuple[float, float]:
    """pymavlink per frame in µs, tight loops: (pack, encode + pack)."""
    mav = mavlink.MAVLink(None, 1, 1)
    flat = [message_of(m) for frame in per_frame for m in frame]
    built = [[_arguments(m) for m in frame] for frame in per_frame]
    n = len(per_frame)

    def pack() -> int:
        for m in flat:
            m.pack(mav)
        return len(flat)

    def encode_pack() -> int:
        for frame in built:
            for cls, args in frame:
                cls(*args).pack(mav)
        return n

    return _best(pack, repeat) / n / 1e3, _best(encode_pack, repeat) / n / 1e3


def tight_baseline(frames: int, repeat: int) -> Callable[[], float]:
    """A measurement of pymavlink building and packing in a tight loop (µs per frame), short
    enough to take before and after each step of the daemon's ramp."""
    per_frame = sent_messages(FrameStream(200.0), frames)

    def measure() -> float:
        return baselines(per_frame, repeat)[1]

    return measure


def paced(rate: float, frames: int, ready: Callable[[], None] = lambda: None) -> float:
    """pymavlink building and packing a frame's messages ``rate`` times a second, sleeping in
    between: µs of this thread's CPU per frame, wake-ups included. ``python -m
    navbridge.bench.baseline`` runs it in a process of its own beside the daemon's step at the
    same rate, so both meet the same machine."""
    per_frame = sent_messages(FrameStream(rate), frames)
    mav = mavlink.MAVLink(None, 1, 1)
    built = [[_arguments(m) for m in frame] for frame in per_frame]
    period = 1.0 / rate
    ready()
    start_cpu = time.thread_time_ns()
    due = time.monotonic()
    for frame in built:
        for cls, args in frame:
            cls(*args).pack(mav)
        due += period
        pause = due - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    return (time.thread_time_ns() - start_cpu) / max(len(built), 1) / 1e3


def paced_bridge(rate: float, frames: int, ready: Callable[[], None] = lambda: None) -> float:
    """The bridge's own work (``Bridge.on_serial_data``: decode, translate, pack; no sockets)
    ``rate`` times a second, sleeping in between exactly as :func:`paced` does: µs of this
    thread's CPU per frame, wake-ups included. Beside :func:`paced`, it compares navbridge's
    work with pymavlink's when both find their caches cold."""
    from navbridge.daemon import Bridge

    stream = FrameStream(rate)
    data = stream.frames(0, frames)
    bridge = Bridge(Config())
    feed = bridge.on_serial_data
    # A second of frames before the clock starts: paced() builds its messages first too.
    for chunk in stream.frames(frames, round(rate)):
        feed(chunk)
    period = 1.0 / rate
    ready()
    start_cpu = time.thread_time_ns()
    due = time.monotonic()
    for chunk in data:
        feed(chunk)
        due += period
        pause = due - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    return (time.thread_time_ns() - start_cpu) / max(len(data), 1) / 1e3


def paced_sleep(rate: float, frames: int, ready: Callable[[], None] = lambda: None) -> float:
    """The pacing of :func:`paced` and :func:`paced_bridge` with no work between the sleeps:
    µs of this thread's CPU per wake-up, the part of their figures that is waking at all."""
    period = 1.0 / rate
    ready()
    start_cpu = time.thread_time_ns()
    due = time.monotonic()
    for _ in range(frames):
        due += period
        pause = due - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    return (time.thread_time_ns() - start_cpu) / max(frames, 1) / 1e3


def _raise(cls: type, exc: Exception) -> None:
    raise exc


def work_alone(stream: FrameStream, count: int, repeat: int) -> float:
    """µs per frame of the three parts a frame goes through, back to back with nothing
    between: the decoder's feed, the translator's on_frame, the packer's pack_all and the
    datagram's join; no Core, no Output, no daemon. What :func:`bridging` would cost with all
    that joins the parts gone."""
    from navbridge.core.core import Core

    frames = stream.frames(0, count)

    def run() -> int:
        core = Core(core_settings(Config()), boot_time=0.0)
        feed = core.decoder.feed
        translate = core.translator.on_frame
        pack = core.packer.pack_all
        join = b"".join
        now = 0.0
        for f in frames:
            now += 0.005
            for frame in feed(f):
                if isinstance(frame, NavFrame):
                    packets, _ = pack(translate(frame, now, UNIX_START + now), _raise)
                    join(packets)
        return count

    return _best(run, repeat) / count / 1e3


def decoding(stream: FrameStream, count: int, repeat: int) -> tuple[float, float, float]:
    """(frames/s and MB/s of one big feed, µs per frame of one feed per frame)."""
    frames = stream.frames(0, count)
    data = b"".join(frames)

    def bulk() -> int:
        return len(FrameDecoder().feed(data))

    bulk_ns = _best(bulk, repeat)

    def single() -> int:
        decoder = FrameDecoder()
        for f in frames:
            decoder.feed(f)
        return count

    single_ns = _best(single, repeat)
    return count / (bulk_ns / 1e9), len(data) / 1e6 / (bulk_ns / 1e9), single_ns / count / 1e3


def translating(stream: FrameStream, count: int, repeat: int) -> float:
    """µs per frame of Translator.on_frame, with the ticks the daemon would make."""
    frames = [stream.nav_frame(k) for k in range(count)]
    config = Config()
    stats = DecoderStats()

    def run() -> int:
        translator = Translator(core_settings(config).translator, boot_time=0.0)
        tick_at = 0.0
        for k, frame in enumerate(frames):
            now = k / stream.rate
            translator.on_frame(frame, now, UNIX_START + now)
            if now >= tick_at:
                translator.tick(now, UNIX_START + now, True, stats)
                tick_at = next_tick(translator, now)
        return count

    return _best(run, repeat) / count / 1e3


def bridging(stream: FrameStream, count: int, repeat: int) -> float:
    """µs per frame of Bridge.on_serial_data: everything but the sockets (none are open)."""
    from navbridge.daemon import Bridge

    frames = stream.frames(0, count)

    def run() -> int:
        bridge = Bridge(Config())
        for f in frames:
            bridge.on_serial_data(f)
        return count

    return _best(run, repeat) / count / 1e3


def bulk_decoding(stream: FrameStream, count: int, repeat: int) -> tuple[Any, Any, Any, str]:
    """``navbridge decode`` of a capture file: (columnar frames/s, MB/s, CSV frames/s, note)."""
    try:
        import numpy  # noqa: F401
    except ImportError:
        return None, None, None, "numpy is not installed (pip install 'navbridge[tools]')"
    from navbridge.capture.navcap import pack_header, pack_records
    from navbridge.offline.decode import decode, timed_chunks
    from navbridge.offline.framearray import locate, nav_table
    from navbridge.offline.inputs import read_capture

    frames = stream.frames(0, count)
    body = b"".join(pack_records(round(k * 1e6 / stream.rate), f) for k, f in enumerate(frames))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.navcap"
        path.write_bytes(pack_header(round(UNIX_START * 1e6), 921600) + body)
        size = sum(len(f) for f in frames)

        def columnar() -> int:
            located = locate(timed_chunks([read_capture(path)]))
            nav_table(located)
            return count

        def csv() -> int:
            decode([read_capture(path)], "csv", io.StringIO())
            return count

        columnar_ns = _best(columnar, repeat)
        csv_ns = _best(csv, repeat)
    note = f"{count} frames in a capture file of {size / 1e6:.1f} MB"
    return (
        count / (columnar_ns / 1e9),
        size / 1e6 / (columnar_ns / 1e9),
        count / (csv_ns / 1e9),
        note,
    )


def run(frames: int, repeat: int, rate: float) -> CoreResult:
    """Everything measured in this process."""
    stream = FrameStream(rate)
    per_frame = sent_messages(stream, frames)
    pack_us, encode_us = baselines(per_frame, repeat)
    decode_fps, decode_mbps, feed_us = decoding(stream, frames, repeat)
    bulk_fps, bulk_mbps, csv_fps, note = bulk_decoding(stream, frames, repeat)
    return CoreResult(
        frames=frames,
        messages_per_frame=sum(map(len, per_frame)) / len(per_frame),
        baseline_pack_us=pack_us,
        baseline_encode_pack_us=encode_us,
        decode_frames_per_s=decode_fps,
        decode_mb_per_s=decode_mbps,
        decode_feed_us=feed_us,
        translate_us=translating(stream, frames, repeat),
        bridge_us=bridging(stream, frames, repeat),
        bulk_frames_per_s=bulk_fps,
        bulk_mb_per_s=bulk_mbps,
        bulk_csv_frames_per_s=csv_fps,
        bulk_note=note,
    )
