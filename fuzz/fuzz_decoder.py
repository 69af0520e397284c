"""Coverage-guided fuzzing of the frame decoder with atheris (libFuzzer for Python).

    .venv/bin/python fuzz/fuzz_decoder.py -max_total_time=30          # 30 s, a fresh corpus
    .venv/bin/python fuzz/fuzz_decoder.py -max_total_time=600 CORPUS  # keep what it finds

The input's first byte picks the direction (device or host frames) and how it is cut into
feeds; the rest is the byte stream. A crash is any exception, or a broken invariant:

- the accounting ``bytes_received == bytes_decoded + bytes_skipped + buffered`` after every feed;
- the same frames and counters whether the stream is fed whole or in the chunks chosen;
- at most one unfinished candidate (< 256 bytes) held back.

Seeds: slices of the golden captures in tests/data, so mutation starts from real frames; the
dictionary fuzz/decoder.dict holds the header and the start of every frame kind.
"""

from __future__ import annotations

import sys

import atheris
from _seeds import REPO, with_corpus

with atheris.instrument_imports(include=["navbridge"]):
    from navbridge.nav.decoder import FROM_DEVICE, FROM_HOST, FrameDecoder


# What fuzz/corpus_coverage.py reports on.
COVERAGE_TARGETS = ["navbridge/nav/decoder.py"]


def seeds() -> list[bytes]:
    out = []
    for path in sorted((REPO / "tests" / "data").glob("*.bin")):
        data = path.read_bytes()
        direction = b"\x01" if path.name.startswith("host-") else b"\x00"
        out.append(direction + data[:600])
        out.append(direction + data[len(data) // 2 : len(data) // 2 + 600])
    return out


def test_one_input(data: bytes) -> None:
    if not data:
        return
    control, stream = data[0], data[1:]
    types = FROM_HOST if control & 1 else FROM_DEVICE
    step = (control >> 1) + 1  # 1..128 bytes a feed

    whole = FrameDecoder(types)
    expected = [repr(f) for f in whole.feed(stream)]

    pieces = FrameDecoder(types)
    got: list[str] = []
    for at in range(0, len(stream), step):
        got.extend(repr(f) for f in pieces.feed(stream[at : at + step]))
        s = pieces.stats
        if s.bytes_received != s.bytes_decoded + s.bytes_skipped + pieces.buffered:
            raise AssertionError(f"accounting broken: {s} buffered {pieces.buffered}")
    if got != expected:
        raise AssertionError(f"chunks of {step} gave other frames than the whole stream")
    if pieces.stats != whole.stats:
        raise AssertionError(f"counters differ: {pieces.stats} vs {whole.stats}")
    if not 0 <= whole.buffered < 256:
        raise AssertionError(f"{whole.buffered} bytes held back")


def main() -> None:
    atheris.Setup(with_corpus(sys.argv, "decoder", seeds()), test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
