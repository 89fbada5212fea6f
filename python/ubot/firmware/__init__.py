"""The host side of the coil-driver firmware.

* ``protocol``: the wire protocol (frames, messages, scalings), from ``protocol_defs.h``.
* ``link``: ``Link``, the serial client (port, pty or pyserial URL); one reply per request.
* ``emulator``: the real firmware binary in simavr, for tests, the twin and users without a rig.
"""
