"""smallobs_lite: learn, run and tweak "LiDAR guided Small obstacle Segmentation" (IROS 2020).

The method on one frame and on a sequence::

    import smallobs_lite as sol
    seq = sol.load_sequence("data_samples/test/syn_test_curb")
    res = sol.run_frame(seq.read_frame(0), seq.calibration)   # breakpoints ... map
    pipe = sol.Pipeline("aggregation", sol.MethodParams())     # + temporal propagation
    maps = [pipe(seq.read_frame(k), seq) for k in seq.indices]

The package is laid out by the method's stages; imports only go down this list:

==============  ===========================================================  ========
package         what                                                         chapter
==============  ===========================================================  ========
``params``      one frozen dataclass of parameters per stage                 02
``geometry``    frames, rigid transforms, projection (conventions stated)    00, 05
``data``        calibration, sequences, PCD / KITTI readers, ground truth    00, 01, 08
``lidar``       breakpoints, road isolation, segments, RANSAC / Conv-1D      02
``maps``        Gaussian confidence maps, temporal propagation               03, 04
``pipeline``    :func:`run_frame` and the stateful :class:`Pipeline`         02, 04
``evaluation``  IDR / iFDR / PDR / mIoU, LiDAR and map scores                02, 03, 07
``extrinsics``  Hausdorff refinement of T_cam_lidar, observability           05
``segmenter``   the 4-channel network, its inputs, training                  06
``synth``       the synthetic VLP-16 + camera world                          01
``ablation``    the paper's Tables 1, 4, 5, 6 on the course data             07
``course``      environment check, plots, sliders, exercises                 all
``report``      one recording through the method (``frame`` command)         08
==============  ===========================================================  ========

Conventions (frames, shapes) are stated once in :mod:`smallobs_lite.geometry`.
"""

import os

# Before torch loads its OpenMP runtime: idle threads sleep instead of spinning. Measured on
# a 2-core machine, one training step (8 crops of 96x192, the recipe's crops then) on two
# threads took 444 ms spinning and 350 ms sleeping (one thread: 608), and with another
# job on one core 1131 ms spinning against 707 sleeping. It changes when threads wait,
# not what they compute. A value the user set is kept; imported after torch, it has no
# effect.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# glibc's allocator keeps numpy's mid-size temporaries mapped (see the module), unless
# the user chose its settings.
from . import _malloc  # noqa: F401, I001

# numpy's BLAS on one thread, unless the user chose a count (see the module): before
# anything here imports numpy.
from . import _blas  # noqa: F401
from .course.environment import quick_mode, setup
from .data import Calibration, Frame, Sequence, load_sequence, load_split
from .optional import import_open3d
from .params import (
    ConfidenceParams,
    LidarParams,
    MethodParams,
    RefineParams,
    TemporalParams,
    TrainParams,
)
from .pipeline import FrameResult, Pipeline, run_frame

__version__ = "0.1.0"

__all__ = [
    "run_frame", "Pipeline", "FrameResult", "load_sequence", "load_split", "Sequence",
    "Frame", "Calibration", "MethodParams", "LidarParams", "ConfidenceParams",
    "TemporalParams", "RefineParams", "TrainParams", "setup", "import_open3d", "quick_mode",
    "__version__",
]
