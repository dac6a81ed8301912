"""Vehicles: the paper's AUV written by hand (:mod:`.auv`), and the symbolic toolkit for any system of form (1)
(:mod:`.symbolic`)."""
