"""The web console: a page served by the daemon itself (docs/web.md)."""
