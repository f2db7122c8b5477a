"""Looking at runs: rerun recordings, the 3D scene, offscreen video, the GL backend.

Imports :mod:`twolink_mj.runs` and below.
"""
