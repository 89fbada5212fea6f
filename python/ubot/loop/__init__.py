"""The control loop of ``ubot run``: frame → tracker → controller → link → firmware.

* ``config``: ``RunConfig``, one validated file (TOML or JSON) plus flags.
* ``session``: the per-frame cycle and its crash-safe log row.
* ``commander``: one command per frame to the firmware, answers collected later.
* ``programs``: what the loop does: the paper's experiment, or following a path.
* ``run``: set-up of rig or twin, the program, and a teardown that always ends with the
  coils off.
* ``view``: the optional OpenCV window.
"""
