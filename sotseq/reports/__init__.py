"""Reports: plots written to files, and the evaluation of identification against ground truth.

- :mod:`sotseq.reports.plotting`: task trajectories, fits, projected-motion norms, timelines.
- :mod:`sotseq.reports.evaluation`: exact-set accuracy, F1, parameter errors over seeds.
"""
