"""Human motion: BVH import, retargeting onto the human model, and actions read from it.

- :mod:`sotseq.human.bvh`: BVH files, checked then parsed.
- :mod:`sotseq.human.retarget`: skeleton maps and IK retargeting onto a robot model.
- :mod:`sotseq.human.actions`: reaches, punches and walking read from the retargeted motion.
"""
