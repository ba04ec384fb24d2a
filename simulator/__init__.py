"""SOE simulator: the station program and the shotcrete simulation.

Pure Python (numpy, numba, trimesh, pybullet, moderngl); it never imports Django.
Units are SI inside (metres, seconds, cubic metres); millimetres only at the edges.
"""

from pathlib import Path as _Path

from simulator.compiled_cache import install as _install_compiled_cache

__version__ = "0.1.0"

_install_compiled_cache(_Path(__file__).resolve().parent)
