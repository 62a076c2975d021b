# Every configurable value; relative paths are relative to this file; CLI: --set section.key=value.
paths:
  synth: data/synth            # flora synth output (logs/, maps/, synth_manifest.json)
  logs: data/synth/logs        # nuPlan log databases read by the ETL (point at nuplan-v1.1/splits/<split>)
  maps: data/synth/maps        # nuPlan maps root (nuplan-maps-v1.0.json + <location>/<version>/map.gpkg)
  predicates: data/predicates
  negatives: data/negatives    # perturbed windows (AUROC negatives, neural-critic training)
  models: models
  metrics: metrics
  reports: reports
  real: data/real              # flora import output (logs/, maps/) of the real-data pipeline
  mlflow_db: mlflow.db         # MLflow sqlite backend (made absolute at run time)

synth:
  logs: 20                     # number of logs; × scale
  first_log: 0                 # logs first_log … first_log + logs − 1 (held-out profiles start later)
  seed: 0
  duration_s: 120.0            # recorded seconds per log (20 Hz)
  locations: [us-nv-las-vegas-strip, us-pa-pittsburgh-hazelwood]
  scale: 1.0                   # --scale for benchmark-sized data
  workers: 2                   # spawn-based worker processes

etl:
  window_steps: 80             # 4 s at 20 Hz (docs/method.md §1)
  hz: 20.0
  stride: 4                    # within a run of tagged frames, every 4th frame starts a window
  split: {train: 0.7, val: 0.15, test: 0.15}   # by log, never by window
  seed: 0
  workers: 2                   # spawn-based process pool

scenarios:
  # nuPlan scenario_tag.type → the 9 scenario types (docs/method.md §1); version the table when it changes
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

predicates:
  # per type, the condition predicates used (all 20 actions always are); names: docs/method.md §2
  conditions:
    change_lane: [LeftLaneAvailable, RightLaneAvailable, CanChangeLaneLeft, CanChangeLaneRight,
                  VehicleLeftFront, VehicleLeftRear, VehicleRightFront, VehicleRightRear,
                  LeadVehicle, LeadClose, LeadSlower, TrailingClose, CutIn, OnRoute,
                  RouteTurnsLeft, RouteTurnsRight, HighSpeedLimit, EgoFast, NarrowLane,
                  InIntersection]
    following: [LeadVehicle, LeadClose, LeadSlower, LeadStopped, LeadBraking, CutIn, TrailingClose,
                StalledTraffic, CanCruise, CanDecelerateNormal, EgoStopped, EgoSlow, EgoFast,
                EgoOverSpeed, HighSpeedLimit, LowSpeedLimit, TrafficLightRed, NearStopLine,
                ApproachingIntersection, LaneCurvatureHigh]
    near_static: [StaticObstacleAhead, StaticObstacleInLane, ConstructionZoneNear, TrafficConeNear,
                  DrivableMarginSmall, NarrowLane, LeftLaneAvailable, RightLaneAvailable,
                  CanChangeLaneLeft, CanChangeLaneRight, LeadVehicle, LeadClose, OncomingVehicle,
                  EgoSlow, EgoStopped, PedestrianNear]
    near_vru: [PedestrianNear, BikeNear, VRUCrossing, VRUInPath, MultipleVRUs, VRUInCrosswalk,
               OnCrosswalk, CrosswalkAhead, InIntersection, InCarpark, TrafficLightRed,
               TrafficLightGreen, LeadVehicle, LeadClose, EgoStopped, EgoSlow,
               DrivableMarginSmall]
    turn: [RouteTurnsLeft, RouteTurnsRight, RouteStraight, InIntersection, ApproachingIntersection,
           LaneCurvatureHigh, TrafficLightRed, TrafficLightYellow, TrafficLightGreen,
           StopSignAhead, OncomingVehicle, CrossingVehicle, PedestrianNear, VRUCrossing,
           OnCrosswalk, CrosswalkAhead, LeadVehicle, LeadClose, EgoFast, EgoSlow]
    stopping: [TrafficLightRed, TrafficLightYellow, TrafficLightGreen, NearStopLine, AtStopLine,
               StopSignAhead, ApproachingIntersection, CanStop, CanDecelerateNormal, LeadVehicle,
               LeadClose, LeadStopped, LeadBraking, StalledTraffic, VRUCrossing, VRUInPath,
               EgoStopped, EgoSlow, EgoFast, NearRouteEnd]
    starting: [TrafficLightRed, TrafficLightYellow, TrafficLightGreen, AtStopLine, StopSignAhead,
               CanStart, CanCruise, LeadVehicle, LeadClose, LeadStopped, StalledTraffic, EgoStopped,
               EgoSlow, InIntersection, VRUInPath, PedestrianNear, CrossingVehicle, OnRoute]
    stationary: [EgoStopped, TrafficLightRed, TrafficLightGreen, AtStopLine, StopSignAhead,
                 LeadVehicle, LeadClose, LeadStopped, StalledTraffic, CanStart, TrailingClose,
                 VRUInPath, PedestrianNear, InCarpark, OnPickupDropoff, NearRouteEnd]
    traversing: [InIntersection, ApproachingIntersection, TrafficLightRed, TrafficLightGreen,
                 OnCrosswalk, CrosswalkAhead, InCarpark, OnPickupDropoff, NarrowLane,
                 HighSpeedLimit, CrossingVehicle, OncomingVehicle, LongVehicleNear,
                 HighSpeedVehicleNear, MultipleVehiclesNear, LeadVehicle, LeadClose, EgoFast,
                 EgoSlow, PedestrianNear]
  all_types: all            # the "all types" model uses all 63

training:
  members: 10                  # ensemble members per scenario type
  temporal_layers: 2           # stacked {G, F, identity} layers
  hardness: 30.0               # h of soft min/max (≤ 40) (docs/tuning.md, "training.hardness")
  aggregation: tree            # tree (log depth) | chain (paper's left fold) (docs/tuning.md, "training.aggregation")
  lr: 1.0e-2                   # Adam; the paper's 1e-4 learns nothing in this budget (docs/tuning.md, "training.lr")
  batch_size: 32
  alpha: 1.0e-3                # θ tightening step, α/lr as the paper's (docs/tuning.md, "training.alpha / beta")
  norms: [InDrivable, NoCollision, SafeTTC, SpeedLimit, Comfortable, SmoothSteering, CenterInLane,
          FollowDistance, KeepsPace]   # literals kept positive (docs/method.md §3, "Norms")
  beta: 1.0e-1                 # ∧-weight step, β/lr as the paper's (docs/tuning.md, "training.alpha / beta")
  beta_temporal: 1.0e-2        # G / F step toward the stricter operator (docs/tuning.md, "Pace and temporal bias")
  w_max: 5.0                   # cap of the ∧ gate logit; at 2.0 members drift to ⊤ (docs/tuning.md, "training.w_max")
  max_epochs: 150              # the val-loss stop (patience 10) ends every type first (docs/tuning.md, "training.max_train_windows")
  patience: 10                 # early stop: epochs without a better val loss (`stop`)
  select_accept: 0.95          # accept_auroc: val demonstrations to accept
  stop: val_loss               # selected | val_loss: what `patience` counts (the paper's: val loss)
  select: accept_auroc         # val_auroc | val_loss | accept_auroc: best AUROC accepting select_accept of val (docs/tuning.md, "training.select")
  max_train_windows: null      # all of a type's train windows; N: a seeded subset (docs/tuning.md, "training.max_train_windows")
  pool_below_train: 0          # a type with fewer windows trains on all types' (training/pooling.py); 0: never
  pool_below_val: 0
  min_epoch_windows: 512       # ≥ this many windows an epoch (docs/tuning.md, "training.min_epoch_windows")
  max_eval_windows: 250        # val windows (and up to 2× as many negatives) scored each epoch
  theta_jitter: 0.05           # members start from θ_init ± 5 % of the range (own seeds)
  sign_init: actions           # random | data | actions: action literals true on the demonstrations (docs/tuning.md, "training.sign_init")
  crisp_off: 0.2               # soft gates: |tanh w| below it in an ∨ pair reads off (docs/tuning.md, "training.crisp_off")
  crisp_and: 0.6               # soft gates: ∧ where w∧ ≥ it, else ∨ (docs/tuning.md, "training.crisp_and")
  pairs: driving               # all | driving: no condition–condition pair, c–a pairs ∨ (docs/method.md §3)
  aggregate_ops: and           # gated | and: aggregation and ensemble fixed to ∧ (docs/method.md §3)
  gates: straight              # soft | straight: one-hot / sign forward, softmax / tanh gradient (docs/method.md §3)
  min_support: 0.05            # prune rules whose condition holds on fewer train windows (docs/method.md §4)
  min_confidence: 0.99         # prune rules the train windows break more often (docs/method.md §4)
  prune_windows: 512           # train windows sampled for each pruning
  prune_every: 4               # steps between prunings
  calibrate: [KeepsPace]       # norms whose θ go to the tightest the train demonstrations keep (docs/method.md §4)
  calibrate_tolerance: 0.01    # share of train windows the calibration may lose (as min_confidence's 1 %)
  calibrate_windows: 2000      # train windows sampled for it
  shared_theta: true           # one θ per predicate for all members (docs/method.md §3)
  seed: 0
  device: auto                 # auto | cpu | cuda
  threads: 2                   # intra-op; 1 when stages share cores (docs/tuning.md, "training.threads")
  experiment: flora            # MLflow experiment

critic:                        # neural-critic baseline (NC): a re-creation trained on the same windows
  hidden: 64
  lr: 1.0e-3
  batch_size: 64
  max_epochs: 30
  patience: 5
  max_train_windows: 2000      # positives per type; negatives are the train perturbations of data/negatives
  seed: 0
  threads: 2                   # as training.threads (docs/tuning.md, "critic.threads")

evaluation:
  proposals:
    speed_fractions: [0.2, 0.4, 0.6, 0.8, 1.0]   # × speed limit, IDM along the route centre line (PDM-style)
    lateral_offsets_m: [-1.0, 0.0, 1.0]
    horizon_s: 4.0
    at_accels_mps2: [-4.0, -2.0, -1.0, 0.0, 1.0] # acceleration-time sampler (proposer ablation)
    at_durations_s: [1.0, 2.0, 4.0]
  num_proposals: 15            # 3..30 (a subset / refinement of the grid above)
  proposer: pdm                # pdm | at
  scenario_s: 15.0             # closed-loop seconds per scenario
  replan_hz: 10.0              # 20 | 10 | 5
  split: test                  # the held-out logs (val for development; never tune on test)
  scenarios_per_type: 2        # scenarios per type (seeded pick; never tuned on); 2 keeps `dvc repro` short
  scorers: [sln, crisp, er, nc]   # crisp: the extracted rules (hard semantics)
  modes: [non_reactive, reactive]
  ablation_scenarios_per_type: 1
  ablation_num_proposals: [3, 5, 10, 15, 20, 30]
  ablation_replan_hz: [20.0, 10.0, 5.0]
  ablation_proposers: [pdm, at]
  tie_break: random            # random | progress | first: among scores within tie_tol of the best (docs/method.md §6)
  tie_tol: 1.0e-3
  ablation_tie_breaks: [random, progress, first]
  scenario_list: null             # a committed scenario list (JSON), or null: the seeded pick above
  ablation_scorers: [sln]
  bootstrap_resamples: 10000       # every interval: percentile bootstrap over scenarios
  interval_level: 0.95
  seed: 0
  workers: 2

executor:                          # where ETL logs and evaluation scenarios run; results do not depend on it
  backend: process                 # process | ray (pip install '.[ray]')
  ray_address: null                # an existing cluster, e.g. ray://head:10001; null: a local ray.init()

real:                              # recorded driving of other datasets (flora import, profiles/real)
  sources:                         # licensed CC BY-NC-SA / ODbL: read in place, never copied here
    av2: ../shared/real/av2
    nuscenes: ../shared/real/nuscenes_mini_10hz
    commonroad: ../shared/real/ngsim_commonroad
  bandwidth_s: 0.5                 # local-cubic half-window for ~10 Hz tracks (docs/tuning.md)
  dense_bandwidth_s: 1.0           # for AV2's ~200 Hz ego poses (cm jitter)
  keyframe_hz: 2.0                 # nuScenes agents: 2 Hz keyframes drawn at 10 Hz by straight lines
  keyframe_bandwidth_s: 1.5
  max_gap_s: 0.5
  min_track_s: 4.0                 # one 4 s window (80 steps); NGSIM scenarios run 3-10 s
  agent_centric: true
  ego_length_m: [3.5, 6.5]         # cars only: the ego box is a car's
  speed_ratio: [0.8, 1.25]         # derived / stored speed (README: time-step errors show 2-5x)
  min_map_coverage: 0.9
