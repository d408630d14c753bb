"""smallobs_lite: learn, run and tweak "LiDAR guided Small obstacle Segmentation" (IROS 2020).

Chapters (``notebooks/``) and the modules that hold their helpers:

* 00 setup check ............ :mod:`smallobs_lite.environment`, :mod:`smallobs_lite.data`,
  :mod:`smallobs_lite.geometry`

Conventions (frames, shapes) are stated once in :mod:`smallobs_lite.geometry`.
"""

from .environment import import_open3d, setup

__version__ = "0.1.0"

__all__ = ["setup", "import_open3d", "__version__"]
