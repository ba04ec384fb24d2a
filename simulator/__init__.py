"""SOE simulator: the station program and the shotcrete simulation.

Pure Python (numpy, numba, trimesh, pybullet, moderngl); it never imports Django.
Units are SI inside (metres, seconds, cubic metres); millimetres only at the edges.
"""

__version__ = "0.1.0"
