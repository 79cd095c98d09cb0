"""Load every compiled (numba) kernel of the soil model and the controllers once, at import.

Imported by the sweep's forkserver (studies/sweep.py, ``_PRELOAD``): the worker processes it
forks then start with the kernels in memory; otherwise each worker loads them from numba's
on-disk cache on its first run (~0.3 s a worker).  Importing this module anywhere else is
harmless (a few tenths of a second once per process).
"""
from __future__ import annotations

from controller import kernels as controller_kernels
from fem_soil import cutting, kernels

kernels.warm_up()
cutting.warm_up()
controller_kernels.warm_up()
