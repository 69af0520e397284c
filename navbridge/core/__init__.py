"""The sans-I/O core: the stream table and what is built from it (docs/architecture.md)."""
