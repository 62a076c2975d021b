"""Per-step signals and predicates of plans in their environment, and the stages that write
them as Parquet predicate tensors (docs/method.md §2, docs/architecture.md §3).

    catalogue      the signal catalogue: channel names, units, caps, in channel order
    geometry       (package) the precomputed, vectorised index of one nuPlan map
    signals        `signals_for(scene, plans)` → float32 [N, T, S]
    predicates     (package) the predicate catalogue and its torch / ONNX layer
    tensors        the Parquet predicate tensors: schema and reader (no log reader, no geometry)
    scenes         adapter: nuPlan log tables → the scene and plan arrays of `signals_for`
    perturbations  perturbed versions of demonstrated plans (the negatives)
    etl            `flora etl`: logs → windows → signals → Parquet + manifest.json
    negatives      `flora negatives`: the perturbed windows as predicate tensors

A docstring-only package face: import the modules themselves.
"""
