"""The sans-I/O core: parts that take inputs and ``now`` and return an Output (output.py), and
the device's state that every observer reads (state.py). No I/O, no clock, no asyncio."""
