# The pipeline. Each stage runs one CLI command; deps/params/outs are exactly what it uses.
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
    params:
      - etl
      - scenarios
    outs:
      - data/predicates
