"""Controllers: the public protocol, the paper's design and law, the comparison controllers.

Imports only :mod:`twolink_mj.plant` (and the package's errors and validation).
"""
