"""The closed loop in MuJoCo, what it records, and the metrics of a run.

Imports :mod:`twolink_mj.control` and :mod:`twolink_mj.plant`.
"""
