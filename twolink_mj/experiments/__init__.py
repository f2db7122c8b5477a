"""Studies made of many runs: the paper's reproduction and the controller comparison.

Imports :mod:`twolink_mj.viz` and below; only :mod:`twolink_mj.cli` imports this.
"""
