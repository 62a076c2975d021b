"""Export of a trained ensemble (DESIGN §6): ``onnx`` (scorer.onnx, predicates.onnx), ``rules``
(crisp formulas, simplified CNF, condition→action rules → rules.json, validated against
``rules.schema.json``), ``scorer`` (the runtime: scores and explanations) and ``stage`` (the
`flora export` stage)."""
