"""Files in and out: motion documents (NPZ, JSON, CSV), ROS bags, JSON documents, atomic writes.

- :mod:`sotseq.io.motion_files`: reading and writing motions.
- :mod:`sotseq.io.bags`: ROS bags (ROS 1, ROS 2 sqlite3 and mcap) read as motions.
- :mod:`sotseq.io.files`: bounded reads of regular files, strict text and JSON.
- :mod:`sotseq.io.atomic`: writing a file so that it is whole or absent.
"""
