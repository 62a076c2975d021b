"""The ground floor: what every stage shares; imports no other project package
(docs/architecture.md §2).

    config       the typed configuration loaded from params.yaml with --set overrides
    errors       specific bad-input exceptions (which file, table, column; found vs expected)
    atomic       atomic file writes (temporary file + rename), stable JSON
    pool         one worker function over many jobs in a spawn-based process pool
    allocator    glibc malloc settings: keep freed memory in the process
    tracking     MLflow helpers: one sqlite backend, one experiment, lazy imports
    fpmath       sin, cos, atan2, hypot … in plain IEEE arithmetic: the same bits on any CPU
    fpnumpy      the same as numpy ufuncs, and a BLAS-free convolve
    determinism  pins of torch / MKL / oneDNN kernels, so training is the same on every host
"""
