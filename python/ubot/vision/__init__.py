"""Vision: finding and following bots in microscope frames, and the frames themselves.

* ``calibration``: pixels ↔ µm (y flipped up).
* ``detect``: region and full-frame detection of bot-like blobs.
* ``tracker``: ``Tracker`` (identities, gates, lost state), ``track_frames``.
* ``sources``: cameras, video files and image folders as ``Frame``s.
* ``tracklog``: tracks to run logs, with a recording's commands merged by time.
* ``render``: the synthetic bright-field microscope (frames with ground truth).
* ``recordings``: import of the lab's tracking workbooks (MagScope / MicroRoboScope).
"""
