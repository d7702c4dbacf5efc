import os

# The models' matrices are small (<= a few hundred): OpenBLAS threads only add
# synchronisation, and on a loaded 2-core machine they make a tiny expm 300x slower.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
