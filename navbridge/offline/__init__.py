"""Offline tools on recorded files: decode (CSV, JSONL) and plot, numpy's vectorised decoding
(framearray.py) and the reading of their inputs. See docs/tools.md."""
