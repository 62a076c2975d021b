"""The baselines the SLN scorer is compared with (docs/method.md §6).

    expert_rules     ER: a re-implementation of the PDM-Closed scorer on our signals
    critic           NC's runtime: `Critic.load(model_dir).score(signals)` (onnxruntime + numpy)
    critic_training  `flora critic`: trains NC on demonstrations vs perturbed windows, critic.onnx
"""
