"""A run as data and on disk: its config, its folder, its manifest.

Imports :mod:`twolink_mj.sim` and below.
"""
