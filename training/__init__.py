"""Training of the Scoring Logic Network, per scenario type (docs/method.md §3–§4).

    sln         the network: soft/hard operators, temporal, propositional and aggregation
                layers, the ensemble
    train       `flora train`: Algorithm 1 (Adam + the α/β steps), epoch selection, MLflow
    checkpoint  models/<type>/ensemble.pt: save, and load with weights_only (tensors, plain values)
    auroc       AUROC of demonstrations against perturbed plans (no torch; shared with the critic)
    ablation    `flora ablate`: the paper's α/β ablation (its Table IV) for one type
"""
