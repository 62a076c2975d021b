# FLoRA-pipeline parameters: the single place for every configurable value.
# Relative paths are relative to this file's directory. CLI: --set section.key=value.
paths:
  synth: data/synth            # flora synth output (logs/, maps/, synth_manifest.json)
  logs: data/synth/logs        # nuPlan log databases read by the ETL (point at nuplan-v1.1/splits/<split>)
  maps: data/synth/maps        # nuPlan maps root (nuplan-maps-v1.0.json + <location>/<version>/map.gpkg)
  predicates: data/predicates
  models: models
  metrics: metrics
  reports: reports
  mlflow_db: mlflow.db         # MLflow sqlite backend (made absolute at run time)

synth:
  logs: 12                     # number of logs; × scale
  seed: 0
  duration_s: 120.0            # recorded seconds per log (20 Hz)
  locations: [us-nv-las-vegas-strip, us-pa-pittsburgh-hazelwood]
  scale: 1.0                   # --scale for benchmark-sized data
  workers: 2                   # spawn-based worker processes

scenarios:
  # nuPlan scenario_tag.type → the 9 scenario types (DESIGN §3). Version the table when it changes.
  mapping_version: 1
  types: [change_lane, following, near_static, near_vru, turn, stopping, starting, stationary, traversing]
  # Ordered substring rules: the first rule whose substring occurs in the tag wins.
  rules:
    - {type: change_lane, contains: [changing_lane]}
    - {type: following, contains: [following]}
    - {type: near_static, contains: [near_barrier, near_trafficcone, near_construction]}
    - {type: near_vru, contains: [near_pedestrian, near_bike, behind_pedestrian, behind_bike, crossed_by_bike,
                                 multiple_bikes, multiple_pedestrians, waiting_for_pedestrian]}
    - {type: turn, contains: [turn, high_lateral_acceleration]}
    - {type: stopping, contains: [stopping, on_stopline]}
    - {type: starting, contains: [starting, accelerating]}
    - {type: stationary, contains: [stationary]}
  # Tags that match no rule above, listed explicitly (anything else is counted as unmapped).
  explicit:
    traversing: [traversing_crosswalk, traversing_intersection, traversing_narrow_lane,
                 traversing_pickup_dropoff, traversing_traffic_light_intersection,
                 on_all_way_stop_intersection, on_carpark, on_intersection, on_pickup_dropoff,
                 on_traffic_light_intersection, crossed_by_vehicle, high_magnitude_jerk,
                 high_magnitude_speed, low_magnitude_speed, medium_magnitude_speed,
                 behind_long_vehicle, near_high_speed_vehicle, near_long_vehicle,
                 near_multiple_vehicles]
