"""Sequences of stacks over a long motion (paper §V-B).

- :mod:`sotseq.sequences.segmentation`: sliding-window identification and segment boundaries.
- :mod:`sotseq.sequences.sequence_model`: HMMs over stack instances, trained and stored as JSON.
- :mod:`sotseq.sequences.particle_filter`: online tracking of the stack instance.
- :mod:`sotseq.sequences.streaming`: frame-by-frame segmentation of a live stream.
"""
