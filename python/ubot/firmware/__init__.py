"""The host side of the coil-driver firmware.

* ``protocol_defs``: the protocol's tables and constants as plain data, generated from the
  firmware's ``protocol_defs.h`` (``firmware/tools/gen_protocol_py.py``; do not edit).
* ``protocol``: the wire protocol (frames, messages, scalings) on those tables.
* ``link``: ``Link``, the serial client (port, pty or pyserial URL); one reply per request.
* ``emulator``: the real firmware binary in simavr, for tests, the twin and users without a rig.
"""
