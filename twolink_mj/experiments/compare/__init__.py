"""``twolink compare``: every controller on every maneuver under every torque limit."""
