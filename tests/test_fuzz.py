"""The atheris fuzzers (fuzz/) in CI: every input that ever found a bug is replayed, and each
fuzzer then runs a fixed number of mutations from a fixed seed. A crash or a broken invariant
fails the test, with the input that caused it (libFuzzer writes it under ``tmp_path``).

The mutation run starts from a fixed seed and makes a fixed number of mutations (libFuzzer's
``-seed`` and ``-runs``, Python's hash seed fixed), so that CI repeats what was run before
instead of exploring: two runs of the same code agree to within an edge or two of coverage
(an input or two in the thousands takes another path, and the mutations after it differ).
Exploring new inputs is the job of the long runs in docs/reliability.md, whose finds are
fixed and then kept under fuzz/regressions/FUZZER/. The number of mutations per fuzzer is
NAVBRIDGE_FUZZ_RUNS (default 5000: the decoder's features stop growing by then; 20000 or more
for a deeper run) and the seed NAVBRIDGE_FUZZ_SEED (default 1). Each run prints its figures
(executions, libFuzzer's edge coverage, and the navbridge lines the final corpus executes, from
fuzz/corpus_coverage.py); see them with ``pytest -s``. Each mutation run says on the terminal
when it starts, since pytest shows nothing else until it ends.
"""

from __future__ import annotations

import functools
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("atheris", reason="atheris has wheels for Linux x86_64 only")

REPO = Path(__file__).resolve().parent.parent
RUNS = int(os.environ.get("NAVBRIDGE_FUZZ_RUNS", "5000"))
SEED = int(os.environ.get("NAVBRIDGE_FUZZ_SEED", "1"))
FUZZERS = ["fuzz_decoder", "fuzz_mavlink_input"]
# Python's hash seed decides set and dict-of-str orders, which the coverage feedback sees.
ENV = {**os.environ, "PYTHONHASHSEED": "0"}


def announce(config: pytest.Config, line: str) -> None:
    """A line on pytest's terminal now, past its capture of output (a long step looks hung)."""
    capture = config.pluginmanager.get_plugin("capturemanager")
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if capture is not None and reporter is not None:
        with capture.global_and_fixture_disabled():
            reporter.write(f"\n{line}\n")  # its own line; pytest's dots carry on below it


def regressions(fuzzer: str) -> list[Path]:
    return sorted((REPO / "fuzz" / "regressions" / fuzzer).glob("*"))


@functools.cache
def replay(fuzzer: str) -> subprocess.CompletedProcess[str]:
    """libFuzzer run on every kept input of ``fuzzer`` at once: a fuzzer's start (instrumenting
    pymavlink) costs seconds, the inputs milliseconds. It stops at the first that fails."""
    return subprocess.run(
        [sys.executable, str(REPO / "fuzz" / f"{fuzzer}.py"), *map(str, regressions(fuzzer))],
        capture_output=True,
        text=True,
        timeout=120,
        env=ENV,
    )


@pytest.mark.parametrize(
    "fuzzer, found",
    [(f, path) for f in FUZZERS for path in regressions(f)],
    ids=lambda v: v.name if isinstance(v, Path) else v,
)
def test_an_input_that_once_found_a_bug_passes(fuzzer: str, found: Path) -> None:
    run = replay(fuzzer)
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"Executed {found} in " in run.stderr  # libFuzzer really ran this input


@pytest.mark.parametrize("fuzzer", FUZZERS)
def test_fuzzer_finds_nothing(fuzzer: str, tmp_path: Path, pytestconfig: pytest.Config) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    announce(
        pytestconfig,
        f"{fuzzer}: {RUNS} mutations from seed {SEED}, then the lines its corpus runs:"
        " half a minute or so on 2 cores (NAVBRIDGE_FUZZ_RUNS sets the number)",
    )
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


def test_a_mutation_run_says_what_it_is_doing_while_pytest_captures() -> None:
    # The suite as ./dev test runs it (quiet, output captured), with a short run.
    short_run = "test_fuzzer_finds_nothing and fuzz_decoder"
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", __file__, "-k", short_run],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
        env={**os.environ, "NAVBRIDGE_FUZZ_RUNS": "200"},
    )
    assert run.returncode == 0, run.stdout[-3000:]
    assert "fuzz_decoder: 200 mutations from seed 1" in run.stdout
