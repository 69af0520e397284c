"""Seed corpora for the fuzzers: real inputs to start the mutations from, never stored in git.

libFuzzer writes every input that finds new coverage into the first corpus directory it is
given. A fuzzer run without one gets a fresh temporary directory holding these seeds, so a run
never adds files to the repository; an empty directory given is seeded the same way; give a
directory to keep the corpus between runs.
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def with_corpus(argv: list[str], name: str, seeds: Iterable[bytes]) -> list[str]:
    """``argv`` with a corpus directory of ``seeds`` appended unless one is given, and the
    fuzzer's dictionary (fuzz/NAME.dict) unless one is given or there is none."""
    argv = list(argv)
    dictionary = Path(__file__).with_name(f"{name}.dict")
    if dictionary.exists() and not any(a.startswith("-dict=") for a in argv):
        argv.append(f"-dict={dictionary}")
    given = [Path(a) for a in argv[1:] if not a.startswith("-")]
    if given and (not given[0].is_dir() or any(given[0].iterdir())):
        return argv
    if given:
        corpus = given[0]  # an empty directory: seed it
    else:
        corpus = Path(tempfile.mkdtemp(prefix=f"navbridge-{name}-"))
        argv.append(str(corpus))
    for i, seed in enumerate(seeds):
        (corpus / f"seed-{i:03d}").write_bytes(seed)
    return argv
