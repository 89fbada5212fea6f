"""The control loop of ``ubot run``: rig or twin, experiment or path following."""
