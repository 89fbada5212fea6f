"""The control loop of ``ubot run``: frame → tracker → controller → link → firmware.

* ``config``: ``RunConfig``, nested settings from one validated file (TOML or JSON)
  plus flags; values only.
* ``inputs``: ``RunInputs``, the port checked and the files the settings name, read once
  before a run starts.
* ``rigs``: the ``Rig`` a run drives: the lab's (``HardwareRig``) or the twin
  (``TwinRig``, with its faults and its view of the coils).
* ``session``: the per-frame cycle and its crash-safe log row.
* ``commander``: one command per frame to the firmware, answers collected later.
* ``programs``: what the loop does: the paper's experiment (and its online learning), or
  following a path; ``goals``: several bots to their own goals.
* ``run``: set-up, the program, the ``RunReport``, and a teardown that always ends with
  the coils off.
* ``dashboard``: the live page in the browser.
* ``view``: the optional OpenCV window.
"""
