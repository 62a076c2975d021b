# The pipeline. Each stage runs one CLI command; deps/params/outs are exactly what it uses.
# Code deps: every repo module the stage imports, at any depth (tests/test_dvc.py checks it).
stages:
  synth:
    cmd: python -m pipeline synth
    deps:
      - etl/synth.py
      - etl/synth_map.py
      - etl/synth_traffic.py
      - etl/synth_tags.py
      - etl/nuplan_db_writer.py
      - etl/nuplan_map_writer.py
      - etl/schema.py
    params:
      - synth
    outs:
      - data/synth/logs
      - data/synth/maps
      - data/synth/synth_manifest.json
  etl:
    cmd: python -m pipeline etl
    deps:
      - data/synth/logs
      - data/synth/maps
      - etl/nuplan_db.py
      - etl/nuplan_map.py
      - etl/scenarios.py
      - features/catalogue.py
      - features/geometry.py
      - features/signals.py
      - features/scenes.py
      - features/tensors.py
      - features/predicates.py
      - etl/schema.py
    params:
      - etl
      - scenarios
    outs:
      - data/predicates
  negatives:
    cmd: python -m pipeline negatives
    deps:
      - data/synth/logs
      - data/synth/maps
      - etl/nuplan_db.py
      - etl/nuplan_map.py
      - etl/scenarios.py
      - features/catalogue.py
      - features/tensors.py
      - features/perturbations.py
      - features/negatives.py
      - features/signals.py
      - features/geometry.py
      - features/scenes.py
      - etl/schema.py
      - features/predicates.py
    params:
      - etl
      - scenarios
    outs:
      - data/negatives
  train:
    foreach: ${scenarios.types}
    do:
      cmd: python -m pipeline train --scenario-type ${item}
      deps:
        - data/predicates
        - data/negatives
        - training/sln.py
        - training/train.py
        - features/predicates.py
        - etl/nuplan_db.py
        - etl/nuplan_map.py
        - etl/scenarios.py
        - etl/schema.py
        - features/catalogue.py
        - features/geometry.py
        - features/scenes.py
        - features/signals.py
        - features/tensors.py
        - training/auroc.py
      params:
        - training
        - predicates
      outs:
        - models/${item}/ensemble.pt
        - models/${item}/curves.png:
            cache: false
      metrics:
        - metrics/train/${item}.json:
            cache: false
  export:
    foreach: ${scenarios.types}
    do:
      cmd: python -m pipeline export --scenario-type ${item}
      deps:
        - models/${item}/ensemble.pt
        - data/predicates
        - export/graph.py
        - export/onnx.py
        - export/rules.py
        - export/rules.schema.json
        - export/stage.py
        - features/predicates.py
        - etl/nuplan_db.py
        - etl/nuplan_map.py
        - etl/scenarios.py
        - etl/schema.py
        - export/scorer.py
        - features/catalogue.py
        - features/geometry.py
        - features/scenes.py
        - features/signals.py
        - features/tensors.py
        - training/auroc.py
        - training/sln.py
        - training/train.py
      outs:
        - models/${item}/scorer.onnx
        - models/${item}/predicates.onnx
        - models/${item}/rules.json
      metrics:
        - metrics/export/${item}.json:
            cache: false
  critic:
    foreach: ${scenarios.types}
    do:
      cmd: python -m pipeline critic --scenario-type ${item}
      deps:
        - data/predicates
        - data/negatives
        - evaluation/critic.py
        - export/graph.py
        - etl/nuplan_db.py
        - etl/nuplan_map.py
        - etl/scenarios.py
        - etl/schema.py
        - export/rules.py
        - export/scorer.py
        - features/catalogue.py
        - features/geometry.py
        - features/predicates.py
        - features/scenes.py
        - features/signals.py
        - features/tensors.py
        - training/auroc.py
      params:
        - critic
      outs:
        - models/${item}/critic.onnx
      metrics:
        - metrics/critic/${item}.json:
            cache: false
  evaluate:
    cmd: python -m pipeline evaluate
    deps:
      - data/synth/logs
      - data/synth/maps
      - data/predicates
      - models
      - evaluation/proposals.py
      - evaluation/simulator.py
      - evaluation/metrics.py
      - evaluation/scorers.py
      - evaluation/stage.py
      - evaluation/critic.py
      - export/scorer.py
      - export/graph.py
      - export/onnx.py
      - features/signals.py
      - features/geometry.py
      - etl/nuplan_db.py
      - etl/nuplan_map.py
      - etl/scenarios.py
      - etl/schema.py
      - export/rules.py
      - features/catalogue.py
      - features/predicates.py
      - features/scenes.py
      - features/tensors.py
      - training/auroc.py
      - training/sln.py
      - training/train.py
    params:
      - evaluation
      - etl
    outs:
      - reports/eval_scenarios.json
    metrics:
      - metrics/eval.json:
          cache: false
  report:
    cmd: python -m pipeline report
    deps:
      - metrics/eval.json
      - reports/eval_scenarios.json
      - models
      - metrics/train
      - metrics/critic
      - evaluation/report.py
      - export/scorer.py
      - etl/nuplan_db.py
      - etl/nuplan_map.py
      - etl/scenarios.py
      - etl/schema.py
      - evaluation/critic.py
      - evaluation/metrics.py
      - evaluation/proposals.py
      - evaluation/scorers.py
      - evaluation/simulator.py
      - evaluation/stage.py
      - export/graph.py
      - export/onnx.py
      - export/rules.py
      - features/catalogue.py
      - features/geometry.py
      - features/predicates.py
      - features/scenes.py
      - features/signals.py
      - features/tensors.py
      - training/auroc.py
      - training/sln.py
      - training/train.py
    params:
      - evaluation
    outs:
      - reports/report.html
      - reports/report.md
      - reports/figures
