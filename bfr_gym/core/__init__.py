"""Core math shared by the robot and the controller: compiled helpers, rotations, linear algebra.

Nothing here knows a robot, a path or the controller; everything else may import it.
"""
