"""Repository-wide pytest setup: notebooks and long runs are shortened under test."""

import os

# Read by the notebooks (and their helpers) to shorten long loops; inherited by nbmake kernels.
os.environ.setdefault("VF_DRAKE_QUICK", "1")
