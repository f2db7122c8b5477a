"""What the studies choose from: controllers, maneuvers and tracking tasks, and torque limits.

The comparison and the sweep both stand on this catalogue, and never on each other (an
import-linter ``independence`` contract in pyproject.toml says so).
"""
