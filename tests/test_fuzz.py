"""The atheris fuzzers (fuzz/), run for a bounded time in CI: a crash or a broken invariant
fails the test, with the input that caused it (libFuzzer writes it under ``tmp_path``).

Each run prints its figures (executions, libFuzzer's edge coverage, and the navbridge lines the
final corpus executes, from fuzz/corpus_coverage.py); see them with ``pytest -s``. The time per
fuzzer is NAVBRIDGE_FUZZ_SECONDS (default 30); longer runs are documented in
docs/reliability.md.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("atheris", reason="atheris has wheels for Linux x86_64 only")

REPO = Path(__file__).resolve().parent.parent
SECONDS = int(os.environ.get("NAVBRIDGE_FUZZ_SECONDS", "30"))


@pytest.mark.parametrize("fuzzer", ["fuzz_decoder", "fuzz_mavlink_input"])
def test_fuzzer_finds_nothing(fuzzer: str, tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    run = subprocess.run(
        [
            sys.executable,
            str(REPO / "fuzz" / f"{fuzzer}.py"),
            f"-max_total_time={SECONDS}",
            "-print_final_stats=1",
            f"-artifact_prefix={tmp_path}/",
            str(corpus),
        ],
        capture_output=True,
        text=True,
        timeout=SECONDS * 4 + 60,
        cwd=tmp_path,
    )
    log = run.stderr
    crashes = sorted(tmp_path.glob("crash-*")) + sorted(tmp_path.glob("timeout-*"))
    assert run.returncode == 0 and not crashes, (
        f"{fuzzer} found a failure: {crashes}\n{log[-4000:]}"
    )
    executions = int(re.search(r"stat::number_of_executed_units:\s+(\d+)", log).group(1))
    done = re.search(r"DONE\s+cov: (\d+) ft: (\d+) corp: (\d+)", log)
    assert done is not None, log[-2000:]
    assert executions > 1000  # it really ran, not just started
    coverage = subprocess.run(
        [sys.executable, str(REPO / "fuzz" / "corpus_coverage.py"), fuzzer, str(corpus)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert coverage.returncode == 0, coverage.stderr[-2000:]
    print(
        f"\n{fuzzer}: {executions} executions in {SECONDS} s, cov {done.group(1)} edges,"
        f" {done.group(2)} features, corpus {done.group(3)} inputs\n{coverage.stdout}"
    )
