# The pipeline. Each stage runs one CLI command; deps/params/outs are exactly what it uses.
# Code deps: every repo module the stage imports, at any depth (tests/test_dvc.py checks it).
stages:
  synth:
    cmd: python -m pipeline synth
    deps:
      - common/atomic.py
      - common/fpmath.py
      - common/fpnumpy.py
      - common/pool.py
      - etl/nuplan/db_writer.py
      - etl/nuplan/map_writer.py
      - etl/nuplan/schema.py
      - etl/synth/actors.py
      - etl/synth/director.py
      - etl/synth/driver_model.py
      - etl/synth/lane_changes.py
      - etl/synth/layers.py
      - etl/synth/lights.py
      - etl/synth/network.py
      - etl/synth/pedestrians.py
      - etl/synth/recording.py
      - etl/synth/right_of_way.py
      - etl/synth/routes.py
      - etl/synth/stage.py
      - etl/synth/tags.py
      - etl/synth/towns.py
      - etl/synth/traffic.py
      - etl/tags.py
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
      - common/atomic.py
      - common/fingerprint.py
      - common/fpmath.py
      - common/fpnumpy.py
      - common/pool.py
      - etl/nuplan/db.py
      - etl/nuplan/gpkg.py
      - etl/nuplan/log.py
      - etl/nuplan/map_arrays.py
      - etl/nuplan/maps.py
      - etl/nuplan/schema.py
      - etl/scenarios.py
      - features/catalogue.py
      - features/etl.py
      - features/geometry/__init__.py
      - features/geometry/chains.py
      - features/geometry/constants.py
      - features/geometry/grids.py
      - features/geometry/index.py
      - features/geometry/kernels.py
      - features/geometry/kit.py
      - features/geometry/results.py
      - features/predicates/__init__.py
      - features/predicates/library.py
      - features/predicates/terms.py
      - features/scenes.py
      - features/signals/__init__.py
      - features/signals/agents.py
      - features/signals/compute.py
      - features/signals/ego.py
      - features/signals/road.py
      - features/signals/scene.py
      - features/tensors.py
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
      - common/atomic.py
      - common/fingerprint.py
      - common/fpmath.py
      - common/fpnumpy.py
      - common/pool.py
      - etl/nuplan/db.py
      - etl/nuplan/gpkg.py
      - etl/nuplan/log.py
      - etl/nuplan/map_arrays.py
      - etl/nuplan/maps.py
      - etl/nuplan/schema.py
      - etl/scenarios.py
      - features/catalogue.py
      - features/etl.py
      - features/geometry/__init__.py
      - features/geometry/chains.py
      - features/geometry/constants.py
      - features/geometry/grids.py
      - features/geometry/index.py
      - features/geometry/kernels.py
      - features/geometry/kit.py
      - features/geometry/results.py
      - features/negatives.py
      - features/perturbations.py
      - features/predicates/__init__.py
      - features/predicates/library.py
      - features/predicates/terms.py
      - features/scenes.py
      - features/signals/__init__.py
      - features/signals/agents.py
      - features/signals/compute.py
      - features/signals/ego.py
      - features/signals/road.py
      - features/signals/scene.py
      - features/tensors.py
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
        - common/atomic.py
        - common/sampling.py
        - features/catalogue.py
        - features/predicates/__init__.py
        - features/predicates/layer.py
        - features/predicates/library.py
        - features/predicates/terms.py
        - features/tensors.py
        - training/auroc.py
        - training/calibrate.py
        - training/checkpoint.py
        - training/pooling.py
        - training/sln.py
        - training/train.py
      params:
        - training
        - predicates
      outs:
        - models/${item}/ensemble.pt
        - models/${item}/curves.png:
            cache: false
        - models/${item}/train_report.json:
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
        - common/atomic.py
        - export/compiled.py
        - export/graph.py
        - export/onnx.py
        - export/rules/__init__.py
        - export/rules/atoms.py
        - export/rules/cnf.py
        - export/rules/document.py
        - export/rules/extract.py
        - export/rules/fidelity.py
        - export/rules/formula.py
        - export/rules/qm.py
        - export/rules/robustness.py
        - export/rules/ruleset.py
        - export/rules/sat.py
        - export/rules/simplification.py
        - export/rules/text.py
        - export/session.py
        - export/stage.py
        - features/catalogue.py
        - features/predicates/__init__.py
        - features/predicates/layer.py
        - features/predicates/library.py
        - features/predicates/terms.py
        - features/tensors.py
        - training/checkpoint.py
        - training/pooling.py
        - training/sln.py
        - export/rules/rules.schema.json
      params:
        - training.pool_below_train
        - training.pool_below_val
      outs:
        - models/${item}/scorer.onnx
        - models/${item}/predicates.onnx
        - models/${item}/rules.json
        - models/${item}/rules.onnx
        - models/${item}/export_report.json:
            cache: false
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
        - common/atomic.py
        - evaluation/baselines/critic.py
        - evaluation/baselines/critic_training.py
        - export/graph.py
        - export/session.py
        - features/catalogue.py
        - features/tensors.py
        - training/auroc.py
        - training/pooling.py
      params:
        - critic
        - training.pool_below_train
        - training.pool_below_val
      outs:
        - models/${item}/critic.onnx
        - models/${item}/critic_report.json:
            cache: false
      metrics:
        - metrics/critic/${item}.json:
            cache: false
  evaluate:
    cmd: python -m pipeline evaluate
    deps:
      - data/synth/logs
      - data/synth/maps
      - data/predicates
      - models/change_lane
      - models/following
      - models/near_static
      - models/near_vru
      - models/turn
      - models/stopping
      - models/starting
      - models/stationary
      - models/traversing
      - common/atomic.py
      - common/fingerprint.py
      - common/fpmath.py
      - common/fpnumpy.py
      - common/pool.py
      - etl/nuplan/db.py
      - etl/nuplan/gpkg.py
      - etl/nuplan/log.py
      - etl/nuplan/map_arrays.py
      - etl/nuplan/maps.py
      - etl/nuplan/schema.py
      - evaluation/baselines/critic.py
      - evaluation/baselines/expert_rules.py
      - evaluation/metrics/__init__.py
      - evaluation/metrics/boxes.py
      - evaluation/metrics/collisions.py
      - evaluation/metrics/comfort.py
      - evaluation/metrics/compliance.py
      - evaluation/metrics/definitions.py
      - evaluation/metrics/ego.py
      - evaluation/metrics/map_queries.py
      - evaluation/metrics/route.py
      - evaluation/metrics/scenario.py
      - evaluation/metrics/score.py
      - evaluation/planning/agents.py
      - evaluation/planning/bicycle.py
      - evaluation/planning/proposals.py
      - evaluation/planning/simulator.py
      - evaluation/planning/tracker.py
      - evaluation/records.py
      - evaluation/runs.py
      - evaluation/scenarios.py
      - evaluation/scorers.py
      - evaluation/stage.py
      - evaluation/statistics.py
      - evaluation/summary.py
      - export/compiled.py
      - export/crisp.py
      - export/graph.py
      - export/onnx.py
      - export/rules/__init__.py
      - export/rules/atoms.py
      - export/rules/cnf.py
      - export/rules/document.py
      - export/rules/extract.py
      - export/rules/fidelity.py
      - export/rules/formula.py
      - export/rules/qm.py
      - export/rules/robustness.py
      - export/rules/ruleset.py
      - export/rules/sat.py
      - export/rules/simplification.py
      - export/rules/text.py
      - export/scorer.py
      - export/session.py
      - features/catalogue.py
      - features/geometry/__init__.py
      - features/geometry/chains.py
      - features/geometry/constants.py
      - features/geometry/grids.py
      - features/geometry/index.py
      - features/geometry/kernels.py
      - features/geometry/kit.py
      - features/geometry/results.py
      - features/predicates/__init__.py
      - features/predicates/layer.py
      - features/predicates/library.py
      - features/predicates/terms.py
      - features/scenes.py
      - features/signals/__init__.py
      - features/signals/agents.py
      - features/signals/compute.py
      - features/signals/ego.py
      - features/signals/road.py
      - features/signals/scene.py
      - training/checkpoint.py
      - training/sln.py
    params:
      - evaluation
      - etl
    outs:
      - reports/eval_scenarios.json
      - reports/eval_summary.json
    metrics:
      - metrics/eval.json:
          cache: false
  report:
    cmd: python -m pipeline report
    deps:
      - reports/eval_summary.json
      - reports/eval_scenarios.json
      - data/predicates
      - models/change_lane
      - models/following
      - models/near_static
      - models/near_vru
      - models/turn
      - models/stopping
      - models/starting
      - models/stationary
      - models/traversing
      - common/atomic.py
      - common/fingerprint.py
      - common/fpmath.py
      - common/fpnumpy.py
      - common/pool.py
      - common/sampling.py
      - etl/nuplan/db.py
      - etl/nuplan/gpkg.py
      - etl/nuplan/log.py
      - etl/nuplan/map_arrays.py
      - etl/nuplan/maps.py
      - etl/nuplan/schema.py
      - etl/synth/actors.py
      - evaluation/baselines/critic.py
      - evaluation/baselines/expert_rules.py
      - evaluation/metrics/__init__.py
      - evaluation/metrics/boxes.py
      - evaluation/metrics/collisions.py
      - evaluation/metrics/comfort.py
      - evaluation/metrics/compliance.py
      - evaluation/metrics/definitions.py
      - evaluation/metrics/ego.py
      - evaluation/metrics/map_queries.py
      - evaluation/metrics/route.py
      - evaluation/metrics/scenario.py
      - evaluation/metrics/score.py
      - evaluation/planning/agents.py
      - evaluation/planning/bicycle.py
      - evaluation/planning/proposals.py
      - evaluation/planning/simulator.py
      - evaluation/planning/tracker.py
      - evaluation/records.py
      - evaluation/report.py
      - evaluation/runs.py
      - evaluation/scenarios.py
      - evaluation/scorers.py
      - evaluation/stage.py
      - evaluation/statistics.py
      - evaluation/summary.py
      - evaluation/table1.py
      - evaluation/windows.py
      - export/compiled.py
      - export/crisp.py
      - export/graph.py
      - export/onnx.py
      - export/rules/__init__.py
      - export/rules/atoms.py
      - export/rules/cnf.py
      - export/rules/document.py
      - export/rules/extract.py
      - export/rules/fidelity.py
      - export/rules/formula.py
      - export/rules/qm.py
      - export/rules/robustness.py
      - export/rules/ruleset.py
      - export/rules/sat.py
      - export/rules/simplification.py
      - export/rules/text.py
      - export/scorer.py
      - export/session.py
      - features/catalogue.py
      - features/geometry/__init__.py
      - features/geometry/chains.py
      - features/geometry/constants.py
      - features/geometry/grids.py
      - features/geometry/index.py
      - features/geometry/kernels.py
      - features/geometry/kit.py
      - features/geometry/results.py
      - features/predicates/__init__.py
      - features/predicates/layer.py
      - features/predicates/library.py
      - features/predicates/terms.py
      - features/scenes.py
      - features/signals/__init__.py
      - features/signals/agents.py
      - features/signals/compute.py
      - features/signals/ego.py
      - features/signals/road.py
      - features/signals/scene.py
      - training/checkpoint.py
      - training/sln.py
    params:
      - evaluation
    outs:
      - reports/report.html
      - reports/report.md
      - reports/figures
