# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Process settings of the evaluation CLIs, applied before NumPy is imported.

Imports only the standard library (``ctypes`` where the C library is glibc), so that
``tools/eval_openlane.py`` and ``tools/eval_apollo.py`` can call
:func:`configure_evaluation_process` first thing.
"""
import os
import sys

#: glibc's ``mallopt`` parameter number of ``M_TOP_PAD`` (malloc.h).
_M_TOP_PAD = -2
#: Extra heap kept mapped when the heap grows or shrinks (see below).
HEAP_TOP_PAD_BYTES = 16 << 20


def configure_evaluation_process() -> None:
    """One BLAS thread, and a heap that keeps freed memory mapped.

    * ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` default to 1: the
      evaluation's matrices are tiny and every worker is a process of its own.
    * glibc only: ``mallopt(M_TOP_PAD, 16 MiB)``. The scoring allocates and frees NumPy
      temporaries of a few hundred KB per chunk; with glibc's defaults the heap is trimmed
      and grown again around them, and every regrowth faults its pages in anew (about 20,000
      page faults, a tenth of the run time at 1000 frames; ``docs/evaluation.md``, "Speed").
      The pad keeps them mapped; the peak resident memory does not change (measured). Where
      ``mallopt`` is missing (other C libraries, other systems) nothing is changed.

    Forked workers inherit both settings.
    """
    for variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(variable, '1')
    if not sys.platform.startswith('linux'):
        return
    import ctypes
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt(_M_TOP_PAD, HEAP_TOP_PAD_BYTES)
