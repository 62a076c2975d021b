"""Export of a trained ensemble (docs/architecture.md §4 ONNX files, §5 rules.json).

    graph    ONNX helpers shared with the neural critic: nodes, atomic saves, metadata, parity
    onnx     scorer.onnx (all members fused, predicates inside), predicates.onnx, parity
    crisp    the crisp rules as an ONNX graph (the network in hard mode), for the crisp scorer
    rules    crisp formulas, simplified CNF, condition→action rules → rules.json (rules.schema.json)
    session  what every deployed scorer shares at run time: the onnxruntime session, the input check
    scorer   the deployable runtime `Scorer` (onnxruntime + numpy + features): scores, explanations
    stage    `flora export`: ensemble.pt → the files above, parity, MLflow model registration
"""
