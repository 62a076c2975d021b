# The real-data pipeline (docs/architecture.md §9): `dvc repro profiles/real/dvc.yaml`. It runs
# at the repository root (wdir) with params.yaml layered under profiles/real/params.yaml:
# imports the real recorded driving of real.sources (read in place beside the clone, never
# copied into the repository), cuts windows, trains per type (one model over all types for the
# types with too few windows: training.pool_below_*), exports, trains the critic and evaluates
# closed loop on held-out real recordings; metrics/real/, reports/real/.
# Code deps: every repo module the stage imports (tests/test_dvc.py checks it).
stages:
  import:
    wdir: ../..
    cmd: python -m pipeline import all --params params.yaml --params profiles/real/params.yaml
    deps:
      - ../shared/real/av2
      - ../shared/real/nuscenes_mini_10hz
      - ../shared/real/ngsim_commonroad
      - common/atomic.py
      - common/fpmath.py
      - common/fpnumpy.py
      - common/pool.py
      - etl/nuplan/db.py
      - etl/nuplan/db_writer.py
      - etl/nuplan/gpkg.py
      - etl/nuplan/log.py
      - etl/nuplan/map_arrays.py
      - etl/nuplan/map_writer.py
      - etl/nuplan/maps.py
      - etl/nuplan/schema.py
      - etl/real/av2.py
      - etl/real/av2_map.py
      - etl/real/commonroad.py
      - etl/real/commonroad_map.py
      - etl/real/importer.py
      - etl/real/lane_match.py
      - etl/real/map_layers.py
      - etl/real/nuscenes.py
      - etl/real/nuscenes_map.py
      - etl/real/recording.py
      - etl/real/resample.py
      - etl/real/tag_context.py
      - etl/tags.py
    params:
      - params.yaml:
          - real
    outs:
      - data/real/logs
      - data/real/maps
      - data/real/import_av2.json
      - data/real/import_nuscenes.json
      - data/real/import_commonroad.json
  etl:
    wdir: ../..
    cmd: python -m pipeline etl --params params.yaml --params profiles/real/params.yaml
    deps:
      - data/real/logs
      - data/real/maps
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
      - params.yaml:
          - etl
          - scenarios
      - profiles/real/params.yaml:
          - etl
    outs:
      - data/real/predicates
  negatives:
    wdir: ../..
    cmd: python -m pipeline negatives --params params.yaml --params profiles/real/params.yaml
    deps:
      - data/real/logs
      - data/real/maps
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
      - params.yaml:
          - etl
          - scenarios
      - profiles/real/params.yaml:
          - etl
    outs:
      - data/real/negatives
  train:
    foreach: [change_lane, following, near_static, near_vru, turn, stopping, starting, stationary, traversing]
    do:
      wdir: ../..
      cmd: python -m pipeline train --scenario-type ${item} --params params.yaml --params profiles/real/params.yaml
      deps:
        - data/real/predicates
        - data/real/negatives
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
        - params.yaml:
            - training
            - predicates
        - profiles/real/params.yaml:
            - training
      outs:
        - models/real/${item}/ensemble.pt
        - models/real/${item}/curves.png:
            cache: false
        - models/real/${item}/train_report.json:
            cache: false
      metrics:
        - metrics/real/train/${item}.json:
            cache: false
  export:
    foreach: [change_lane, following, near_static, near_vru, turn, stopping, starting, stationary, traversing]
    do:
      wdir: ../..
      cmd: python -m pipeline export --scenario-type ${item} --params params.yaml --params profiles/real/params.yaml
      deps:
        - models/real/${item}/ensemble.pt
        - data/real/predicates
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
        - profiles/real/params.yaml:
            - training
      outs:
        - models/real/${item}/scorer.onnx
        - models/real/${item}/predicates.onnx
        - models/real/${item}/rules.json
        - models/real/${item}/rules.onnx
        - models/real/${item}/export_report.json:
            cache: false
      metrics:
        - metrics/real/export/${item}.json:
            cache: false
  critic:
    foreach: [change_lane, following, near_static, near_vru, turn, stopping, starting, stationary, traversing]
    do:
      wdir: ../..
      cmd: python -m pipeline critic --scenario-type ${item} --params params.yaml --params profiles/real/params.yaml
      deps:
        - data/real/predicates
        - data/real/negatives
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
        - params.yaml:
            - critic
        - profiles/real/params.yaml:
            - training
      outs:
        - models/real/${item}/critic.onnx
        - models/real/${item}/critic_report.json:
            cache: false
      metrics:
        - metrics/real/critic/${item}.json:
            cache: false
  evaluate:
    wdir: ../..
    cmd: python -m pipeline evaluate --params params.yaml --params profiles/real/params.yaml
    deps:
      - data/real/logs
      - data/real/maps
      - data/real/predicates
      - models/real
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
      - params.yaml:
          - evaluation
          - etl
      - profiles/real/params.yaml:
          - evaluation
    outs:
      - reports/real/eval_scenarios.json
      - reports/real/eval_summary.json
    metrics:
      - metrics/real/eval.json:
          cache: false
  report:
    wdir: ../..
    cmd: python -m pipeline report --params params.yaml --params profiles/real/params.yaml
    deps:
      - data/real/predicates
      - reports/real/eval_summary.json
      - reports/real/eval_scenarios.json
      - models/real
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
      - params.yaml:
          - evaluation
      - profiles/real/params.yaml:
          - evaluation
    outs:
      - reports/real/report.html
      - reports/real/report.md
      - reports/real/figures
  real_report:
    wdir: ../..
    cmd: python -m pipeline real-report --params params.yaml --params profiles/real/params.yaml
    deps:
      - data/real/import_av2.json
      - data/real/import_nuscenes.json
      - data/real/import_commonroad.json
      - data/real/predicates
      - data/real/negatives
      - models/real
      - reports/real/eval_summary.json
      - data/predicates
      - data/negatives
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
      - evaluation/real_data.py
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
      - training/auroc.py
      - training/checkpoint.py
      - training/sln.py
    params:
      - params.yaml:
          - evaluation.seed
    outs:
      - reports/real/real_data.json
      - reports/real/real_data.md
      - reports/real/real_data.html
    metrics:
      - metrics/real/real_data.json:
          cache: false
