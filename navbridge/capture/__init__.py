"""Captures and their use by the daemon: the .navcap format (navcap.py), the capture recorder,
the tlog writer and their rotation, a running daemon's recording, and a capture replayed as the
daemon's byte source. See docs/tools.md."""
