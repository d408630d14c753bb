"""smallobs_lite: learn, run and tweak "LiDAR guided Small obstacle Segmentation" (IROS 2020).

Chapters (``notebooks/``) and the modules that hold their helpers:

* 00 setup check ............ :mod:`smallobs_lite.environment`, :mod:`smallobs_lite.data`,
  :mod:`smallobs_lite.geometry`
* 01 tour of the data ....... :mod:`smallobs_lite.synth`, :mod:`smallobs_lite.plotting`,
  :mod:`smallobs_lite.datasets`
* 02 breakpoint geometry .... :mod:`smallobs_lite.breakpoints`,
  :mod:`smallobs_lite.lidar_baselines`, :mod:`smallobs_lite.lidar_eval`,
  :mod:`smallobs_lite.widgets`
* 03 confidence maps ........ :mod:`smallobs_lite.confidence`, :mod:`smallobs_lite.coverage`
* 04 temporal matching ...... :mod:`smallobs_lite.temporal`
* 05 Hausdorff calibration .. :mod:`smallobs_lite.calibration`

Conventions (frames, shapes) are stated once in :mod:`smallobs_lite.geometry`.
"""

from .environment import import_open3d, quick_mode, setup

__version__ = "0.1.0"

__all__ = ["setup", "import_open3d", "quick_mode", "__version__"]
