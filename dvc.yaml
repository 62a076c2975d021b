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
      - data/synth
