"""Files in and out: motion documents (NPZ, JSON, CSV), JSON documents, atomic writes.

- :mod:`sotseq.io.motion_files`: reading and writing motions.
- :mod:`sotseq.io.files`: bounded reads of regular files, strict text and JSON.
- :mod:`sotseq.io.atomic`: writing a file so that it is whole or absent.
"""
