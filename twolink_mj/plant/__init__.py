"""The plant: the MJCF arm, its nominal parameters, the analytic dynamics, the actuator box.

The bottom layer. Nothing here knows about controllers or runs.
"""
