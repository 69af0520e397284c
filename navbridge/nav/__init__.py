"""The NAV30/NAV40/NAV50 serial protocol, without I/O: layouts, decoder, encoders."""
