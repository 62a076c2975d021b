# The decisive evaluation profile, layered on params.yaml (flora … --params params.yaml --params
# profiles/decisive/params.yaml; `dvc repro profiles/decisive/dvc.yaml` runs it). It evaluates
# the default pipeline's models on held-out logs no model was trained on: 72 more logs of the
# same towns, a committed list of 30 scenarios per type from them, every scorer in both modes,
# and every scorer's ablations on 10 scenarios per type (docs/method.md §6).
paths:
  synth: data/decisive/synth
  logs: data/decisive/synth/logs
  maps: data/decisive/synth/maps
  predicates: data/decisive/predicates
  metrics: metrics/decisive
  reports: reports/decisive
synth:
  logs: 72
  first_log: 20                # after the default profile's 20: other logs of the same towns
etl:
  split: {test: 1.0}           # every held-out log is a test log
evaluation:
  scenario_list: profiles/decisive/scenarios.json   # flora scenarios --per-type 30 --out …
  ablation_scenarios_per_type: 10
  ablation_scorers: [sln, crisp, er, nc]
