"""Golden captures, in gpsd's manner: every tests/data/NAME.bin decodes to exactly NAME.jsonl.

The expected output was written by tests/data/regenerate.py; if a decoding change is intended,
run it and review the diff of the .jsonl files. Each capture is decoded whole, one byte at a time
and at random split points, and must give the same lines, character for character (so a value
that changes by one ulp, or from int to float, fails).
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import random
import sys
from pathlib import Path
from types import ModuleType

import pytest

from navbridge.nav.decoder import FrameDecoder
from navbridge.nav.frames import COMPASS_LAYOUT, NAV_LAYOUT

DATA = Path(__file__).resolve().parent / "data"
CAPTURES = sorted(p.stem for p in DATA.glob("*.bin"))
MAX_CAPTURE_BYTES = 100_000


def _load_regenerate() -> ModuleType:
    spec = importlib.util.spec_from_file_location("regenerate", DATA / "regenerate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("regenerate", module)
    spec.loader.exec_module(module)
    return module


regenerate = _load_regenerate()


def decode_lines(name: str, chunks: list[bytes]) -> list[str]:
    decoder = FrameDecoder(regenerate.frame_types_for(name))
    lines = []
    for chunk in chunks:
        for frame in decoder.feed(chunk):
            lines.append(regenerate.record_line(regenerate.frame_record(frame)))
        s = decoder.stats
        assert s.bytes_received == s.bytes_decoded + s.bytes_skipped + decoder.buffered
    lines.append(regenerate.record_line({"stats": decoder.stats.as_dict()}))
    return lines


def split(data: bytes, cuts: list[int]) -> list[bytes]:
    bounds = [0, *sorted(set(cuts)), len(data)]
    return [data[a:b] for a, b in itertools.pairwise(bounds) if b > a]


def expected(name: str) -> list[str]:
    return (DATA / f"{name}.jsonl").read_text().splitlines()


def assert_same(got: list[str], want: list[str], how: str) -> None:
    assert len(got) == len(want), f"{how}: {len(got) - 1} frames, expected {len(want) - 1}"
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        if g != w:
            gd, wd = json.loads(g), json.loads(w)
            diff = {
                k: (gd.get(k), wd.get(k)) for k in gd.keys() | wd.keys() if gd.get(k) != wd.get(k)
            }
            pytest.fail(f"{how}: line {i + 1} differs (got, expected): {diff or (g, w)}")


def test_the_corpus_is_complete() -> None:
    names = set(CAPTURES)
    assert {"clean-122", "length-116", "length-134", "faults", "gps-loss", "magcal"} <= names
    assert names == {p.stem for p in DATA.glob("*.jsonl")}, "every .bin needs its .jsonl"
    assert names == set(regenerate.CAPTURES), "every capture is made by regenerate.py"
    for name in names:
        assert (DATA / f"{name}.bin").stat().st_size < MAX_CAPTURE_BYTES, name


@pytest.mark.parametrize("name", CAPTURES)
def test_capture_decodes_whole(name: str) -> None:
    data = (DATA / f"{name}.bin").read_bytes()
    assert_same(decode_lines(name, [data]), expected(name), "whole")


@pytest.mark.parametrize("name", CAPTURES)
def test_capture_decodes_a_byte_at_a_time(name: str) -> None:
    data = (DATA / f"{name}.bin").read_bytes()
    chunks = [data[i : i + 1] for i in range(len(data))]
    assert_same(decode_lines(name, chunks), expected(name), "byte at a time")


@pytest.mark.parametrize("name", CAPTURES)
@pytest.mark.parametrize("seed", range(3))
def test_capture_decodes_at_random_splits(name: str, seed: int) -> None:
    data = (DATA / f"{name}.bin").read_bytes()
    rng = random.Random(f"{name}/{seed}")
    cuts = [rng.randrange(1, len(data)) for _ in range(len(data) // 50 + 1)]
    assert_same(decode_lines(name, split(data, cuts)), expected(name), f"split, seed {seed}")


@pytest.mark.parametrize("name", CAPTURES)
def test_records_carry_every_declared_field_in_layout_order(name: str) -> None:
    # A field added to (or renamed in) the layout must show up here, by failing until the
    # captures are regenerated.
    for line in expected(name)[:-1]:
        record = json.loads(line)
        kind = record.pop("type")
        if kind == "NavFrame":
            assert tuple(record) == NAV_LAYOUT.names
        elif kind == "MagCalStatus":
            assert len(record["compasses"]) == 3
            for c in record["compasses"]:
                assert tuple(c) == COMPASS_LAYOUT.names
    assert set(json.loads(expected(name)[-1])) == {"stats"}


def test_the_fault_capture_exercises_every_fault() -> None:
    stats = json.loads(expected("faults")[-1])["stats"]
    assert stats["bad_checksum"] > 0
    assert stats["bytes_skipped"] > 0
    records = [json.loads(line) for line in expected("faults")[:-1]]
    counters = [r["counter"] for r in records]
    assert counters == sorted(counters)
    assert len(counters) < counters[-1] + 1, "some frames were lost to the faults"


def test_the_odd_length_capture_counts_each_kind() -> None:
    stats = json.loads(expected("odd-lengths")[-1])["stats"]
    assert (stats["odd_length"], stats["bad_length"], stats["unknown_id"]) == (4, 1, 1)


def test_garbage_from_a_wrong_baud_rate_never_becomes_a_frame() -> None:
    # 2 s read at the wrong rates, then 1 s at the right one: only that second's frames.
    records = [json.loads(line) for line in expected("wrong-baud")[:-1]]
    assert [r["counter"] for r in records] == list(range(21, 31))
    stats = json.loads(expected("wrong-baud")[-1])["stats"]
    assert stats["bytes_skipped"] > 0 and stats["frames_decoded"] == 10
