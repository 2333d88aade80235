"""fractalcrush: one-dimensional compression of a crushable granular aggregate.

A sample is a grid of right-angled isosceles triangles carved out of one master triangle by
repeated bisection; under a rising macroscopic stress each triangle fractures with the Weibull
probability of eq. (1) of Robertson, Bolton & McDowell (1997), *A numerical representation of
fracturing granular materials*, Int. J. Numer. Anal. Meth. Geomech. 21, 825-843.

>>> from fractalcrush import Sample
>>> s = Sample(grid=(5, 5), m=5.0, a=4.0, seed=0)
>>> s.n_in_sample, s.z
(50, 28)
"""

from ._core import (
    BOUNDARY,
    DISCARDED,
    IN_SAMPLE,
    SPLIT,
    CapacityError,
    NotInSampleError,
    SampleBusyError,
    SampleFileError,
    __version__,
)
from .calibrate import Calibration, calibrate
from .history import FractalFit, History, ModelWarning
from .sample import PRESETS, CapacityWarning, Sample
from .sweep import SweepDefinitionError, read_sweep, summarize_sweep, sweep

__all__ = [
    "PRESETS",
    "BOUNDARY",
    "DISCARDED",
    "IN_SAMPLE",
    "SPLIT",
    "Calibration",
    "CapacityError",
    "CapacityWarning",
    "FractalFit",
    "History",
    "ModelWarning",
    "NotInSampleError",
    "Sample",
    "SampleBusyError",
    "SampleFileError",
    "SweepDefinitionError",
    "__version__",
    "calibrate",
    "read_sweep",
    "summarize_sweep",
    "sweep",
]
