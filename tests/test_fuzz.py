"""The atheris fuzzers (fuzz/) in CI: every input that ever found a bug is replayed, and each
fuzzer then runs a fixed number of mutations from a fixed seed. A crash or a broken invariant
fails the test, with the input that caused it (libFuzzer writes it under ``tmp_path``).

The mutation run starts from a fixed seed and makes a fixed number of mutations (libFuzzer's
``-seed`` and ``-runs``, Python's hash seed fixed), so that CI repeats what was run before
instead of exploring: two runs of the same code agree to within an edge or two of coverage
(an input or two in the thousands takes another path, and the mutations after it differ).
Exploring new inputs is the job of the long runs in docs/reliability.md, whose finds are
fixed and then kept under fuzz/regressions/FUZZER/. The number of mutations per fuzzer is
NAVBRIDGE_FUZZ_RUNS (default 20000) and the seed NAVBRIDGE_FUZZ_SEED (default 1). Each run
prints its figures (executions, libFuzzer's edge coverage, and the navbridge lines the final
corpus executes, from fuzz/corpus_coverage.py); see them with ``pytest -s``.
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
RUNS = int(os.environ.get("NAVBRIDGE_FUZZ_RUNS", "20000"))
SEED = int(os.environ.get("NAVBRIDGE_FUZZ_SEED", "1"))
FUZZERS = ["fuzz_decoder", "fuzz_mavlink_input"]
# Python's hash seed decides set and dict-of-str orders, which the coverage feedback sees.
ENV = {**os.environ, "PYTHONHASHSEED": "0"}


def regressions(fuzzer: str) -> list[Path]:
    return sorted((REPO / "fuzz" / "regressions" / fuzzer).glob("*"))


@pytest.mark.parametrize(
    "fuzzer, found",
    [(f, path) for f in FUZZERS for path in regressions(f)],
    ids=lambda v: v.name if isinstance(v, Path) else v,
)
def test_an_input_that_once_found_a_bug_passes(fuzzer: str, found: Path) -> None:
    run = subprocess.run(
        [sys.executable, str(REPO / "fuzz" / f"{fuzzer}.py"), str(found)],
        capture_output=True,
        text=True,
        timeout=120,
        env=ENV,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "Executed" in run.stderr  # libFuzzer really ran the input


@pytest.mark.parametrize("fuzzer", FUZZERS)
def test_fuzzer_finds_nothing(fuzzer: str, tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    run = subprocess.run(
        [
            sys.executable,
            str(REPO / "fuzz" / f"{fuzzer}.py"),
            f"-runs={RUNS}",
            f"-seed={SEED}",
            "-print_final_stats=1",
            f"-artifact_prefix={tmp_path}/",
            str(corpus),
        ],
        capture_output=True,
        text=True,
        timeout=RUNS // 50 + 120,  # the slowest fuzzer here runs ~550/s
        cwd=tmp_path,
        env=ENV,
    )
    log = run.stderr
    crashes = sorted(tmp_path.glob("crash-*")) + sorted(tmp_path.glob("timeout-*"))
    assert run.returncode == 0 and not crashes, (
        f"{fuzzer} found a failure: {crashes}\n{log[-4000:]}"
    )
    executions = int(re.search(r"stat::number_of_executed_units:\s+(\d+)", log).group(1))
    done = re.search(r"DONE\s+cov: (\d+) ft: (\d+) corp: (\d+)", log)
    assert done is not None, log[-2000:]
    assert executions >= RUNS  # it really ran, not just started
    coverage = subprocess.run(
        [sys.executable, str(REPO / "fuzz" / "corpus_coverage.py"), fuzzer, str(corpus)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert coverage.returncode == 0, coverage.stderr[-2000:]
    print(
        f"\n{fuzzer}: {executions} executions (seed {SEED}), cov {done.group(1)} edges,"
        f" {done.group(2)} features, corpus {done.group(3)} inputs\n{coverage.stdout}"
    )
