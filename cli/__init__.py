"""The `birm` command line.

The planner's linear algebra is on 5×5 matrices: a multi-threaded BLAS only
adds synchronisation (measured: a cold ALM solve 14 ms with OpenBLAS's default
threads against 0.18 ms with one), so the CLI asks for one BLAS thread unless
the user set it. This must happen before numpy is first imported.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
