"""A simulated NAV device, for the demo, ``navbridge simulate`` and the tests.

``vehicle`` (the motion), ``calibration`` (the compass calibration), ``faults`` (what goes wrong)
and ``device`` (frames out, commands in) are pure: the caller passes the time. ``serve`` puts a
device behind a pseudo-terminal or a TCP port.
"""
