# The decisive evaluation (docs/method.md §6): `dvc repro profiles/decisive/dvc.yaml`. It runs
# at the repository root (wdir) with params.yaml layered under profiles/decisive/params.yaml,
# evaluates the default pipeline's models (models/, reproduced first if stale) on held-out
# logs, and writes metrics/decisive/eval.json (with the run's time and host) and its report.
# Code deps: every repo module the stage imports (tests/test_dvc.py checks it).
stages:
  synth:
    wdir: ../..
    cmd: python -m pipeline synth --params params.yaml --params profiles/decisive/params.yaml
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
    params:
      - params.yaml:
          - synth
      - profiles/decisive/params.yaml:
          - synth
    outs:
      - data/decisive/synth/logs
      - data/decisive/synth/maps
      - data/decisive/synth/synth_manifest.json
  etl:
    wdir: ../..
    cmd: python -m pipeline etl --params params.yaml --params profiles/decisive/params.yaml
    deps:
      - data/decisive/synth/logs
      - data/decisive/synth/maps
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
      - profiles/decisive/params.yaml:
          - etl
    outs:
      - data/decisive/predicates
  evaluate:
    wdir: ../..
    cmd: python -m pipeline evaluate --params params.yaml --params profiles/decisive/params.yaml
    deps:
      - data/decisive/synth/logs
      - data/decisive/synth/maps
      - data/decisive/predicates
      - profiles/decisive/scenarios.json
      - models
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
      - profiles/decisive/params.yaml:
          - evaluation
    outs:
      - reports/decisive/eval_scenarios.json
      - reports/decisive/eval_summary.json
    metrics:
      - metrics/decisive/eval.json:
          cache: false
  report:
    wdir: ../..
    cmd: python -m pipeline report --params params.yaml --params profiles/decisive/params.yaml
    deps:
      - reports/decisive/eval_summary.json
      - reports/decisive/eval_scenarios.json
      - models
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
      - evaluation/report.py
      - evaluation/runs.py
      - evaluation/scenarios.py
      - evaluation/scorers.py
      - evaluation/stage.py
      - evaluation/statistics.py
      - evaluation/summary.py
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
      - profiles/decisive/params.yaml:
          - evaluation
    outs:
      - reports/decisive/report.html
      - reports/decisive/report.md
      - reports/decisive/figures
