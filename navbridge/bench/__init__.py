"""The performance benchmark: ``python -m navbridge.bench`` (docs/performance.md).

It runs the real daemon on a real pty with a ground station on real UDP (``daemon.py``), the
sans-I/O core and pymavlink alone in this process (``core.py``), and writes the figures, checked
against the targets, to ``bench/results.json`` and ``bench/results.md`` (``report.py``).
"""
