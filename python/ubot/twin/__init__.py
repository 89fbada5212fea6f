"""The digital twin: the real firmware in simavr driving a simulated rig, filmed by a
synthetic microscope (``ubot run --twin``, ``ubot demo --twin``)."""
