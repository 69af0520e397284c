"""Which lines of navbridge a fuzzer's corpus executes: the coverage figure of a fuzzing run.

    .venv/bin/python fuzz/corpus_coverage.py fuzz_decoder CORPUS_DIR
    .venv/bin/python fuzz/corpus_coverage.py fuzz_mavlink_input CORPUS_DIR

libFuzzer's ``cov:`` counts edges of everything instrumented (pymavlink too); this replays every
input of the corpus through the fuzzer's ``test_one_input`` under the standard library's
``trace`` and prints, for each module the fuzzer targets (its ``COVERAGE_TARGETS``), the lines
of its functions executed out of all their lines, and the total. Functions the fuzzer cannot
reach by design (the decoder's ``as_dict``, say) count as not run: the figure is a floor.
"""

from __future__ import annotations

import importlib
import inspect
import sys
import trace
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def function_lines(path: Path) -> set[int]:
    """The lines of every function body in ``path`` (what runs at import is left out: it ran)."""
    code = compile(path.read_text(), str(path), "exec")
    lines: set[int] = set()
    stack = [code]
    while stack:
        co = stack.pop()
        if co.co_flags & inspect.CO_OPTIMIZED:  # a function, not a module or class body
            # Not its def line: only the call event runs there, which trace does not count.
            first = co.co_firstlineno
            lines.update(line for _, _, line in co.co_lines() if line and line != first)
        stack.extend(c for c in co.co_consts if hasattr(c, "co_lines"))
    return lines


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    sys.path.insert(0, str(HERE))
    inputs = sorted(p for p in Path(argv[2]).iterdir() if p.is_file())
    harness = importlib.import_module(argv[1])
    # Only navbridge is counted; not tracing the libraries' lines keeps this fast.
    tracer = trace.Trace(count=True, trace=False, ignoredirs=[sys.prefix, sys.base_prefix])
    targets = {REPO / t for t in harness.COVERAGE_TARGETS}
    for path in inputs:
        tracer.runfunc(harness.test_one_input, path.read_bytes())
    executed: dict[Path, set[int]] = {}
    for (filename, line), _ in tracer.results().counts.items():
        path = Path(filename).resolve()
        if path in targets:
            executed.setdefault(path, set()).add(line)
    total_run = total_lines = 0
    print(f"{len(inputs)} inputs of {argv[2]}")
    for path in sorted(targets):
        lines = function_lines(path)
        executed.setdefault(path, set())
        run = len(executed[path] & lines)
        total_run += run
        total_lines += len(lines)
        missed = sorted(lines - executed[path])
        shown = ", ".join(map(str, missed[:12])) + (" ..." if len(missed) > 12 else "")
        print(f"  {path.relative_to(REPO)}: {run}/{len(lines)} lines; not run: {shown or '-'}")
    if total_lines:
        print(f"  total: {total_run}/{total_lines} lines ({100 * total_run / total_lines:.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
