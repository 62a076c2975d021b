# FLoRA-pipeline parameters: the single place for every configurable value.
# Relative paths are relative to this file's directory. CLI: --set section.key=value.
paths:
  synth: data/synth            # flora synth output (logs/, maps/, synth_manifest.json)
  logs: data/synth/logs        # nuPlan log databases read by the ETL (point at nuplan-v1.1/splits/<split>)
  maps: data/synth/maps        # nuPlan maps root (nuplan-maps-v1.0.json + <location>/<version>/map.gpkg)
  predicates: data/predicates
  negatives: data/negatives    # perturbed windows (AUROC negatives, neural-critic training)
  models: models
  metrics: metrics
  reports: reports
  mlflow_db: mlflow.db         # MLflow sqlite backend (made absolute at run time)

synth:
  logs: 20                     # number of logs; × scale
  seed: 0
  duration_s: 120.0            # recorded seconds per log (20 Hz)
  locations: [us-nv-las-vegas-strip, us-pa-pittsburgh-hazelwood]
  scale: 1.0                   # --scale for benchmark-sized data
  workers: 2                   # spawn-based worker processes

etl:
  window_steps: 80             # 4 s at 20 Hz (DESIGN §3)
  hz: 20.0
  stride: 4                    # within a run of tagged frames, every 4th frame starts a window
  split: {train: 0.7, val: 0.15, test: 0.15}   # by log, never by window
  seed: 0
  workers: 2                   # spawn-based process pool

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

predicates:
  # per scenario type: which condition predicates to use (all 20 actions are always used);
  # names from features/predicates.py (`flora`'s manifest lists them with formulas and θ)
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
  hardness: 30.0               # h of soft min/max (≤ 40); 10 gave crisp/soft fidelity ≈ 0.6
  aggregation: tree            # tree (log depth) | chain (the paper's left fold); see benchmarks/bench_training.py
  lr: 1.0e-2                   # Adam. DESIGN's 1e-4 learns nothing in this budget (~500 steps): measured
  batch_size: 32
  alpha: 1.0e-3                # θ ← θ − α·sign(∂J/∂θ) after every step (tightening). α/lr = 0.1 as in DESIGN (1e-5 / 1e-4)
  beta: 1.0e-1                 # w∧ ← min(w∧ + β, w_max) after every step. β/lr = 10 as in DESIGN (1e-3 / 1e-4):
                               # at β = lr Adam's ∨-logit growth cancels β and 80–100 % of members were trivial (measured)
  w_max: 5.0                   # cap of the ∧ gate logit. 2.0 vs 5.0, 20 epochs, 9 types, selected by val AUROC (measured):
                               # mean AUROC 0.918 vs 0.934, trivial members up to 50 % vs 0 %, crisp/soft fidelity 0.46 vs 0.70;
                               # at 2.0 Adam's ∨ growth outruns β after ~12 epochs and members drift to ⊤
  max_epochs: 20               # with patience 10 the stop can act; at 12 most types still improved at the last epoch
  patience: 10                 # early stop: epochs without a better val loss
  select: val_auroc            # keep the epoch with the best val AUROC (demos vs perturbed val plans), or val_loss:
                               # α/β lower the score on purpose, so the best val loss tends to be an early, looser epoch
                               # (change_lane: epoch 0, AUROC 0.50, against 0.69 at epoch 8; measured). AUROC ties go to
                               # the better val score (stationary: 0.992 from epoch 7, val −0.30 there, +0.05 at 19), and
                               # `patience` counts epochs without a better selected epoch
  max_train_windows: 500       # per type (a seeded subset): keeps the default `dvc repro` ≤ 15 min on 2 cores
  min_epoch_windows: 512       # an epoch draws ≥ 512 windows (whole shuffled passes): change_lane (183) and starting (240)
                               # made 6–8 steps an epoch, too few to recover from the β step in 20 epochs. starting: val
                               # score −0.48 → +0.69, members positive on 0 → 100 % of val windows (measured)
  max_eval_windows: 250        # val windows (and up to 2× as many negatives) scored each epoch
  theta_jitter: 0.05           # members start from θ_init ± 5 % of the range (own seeds)
  sign_init: random            # negation signs at the start: random | data (each literal true on the demos on average).
                               # data ends the ⊥ members (change_lane 10 → 0, stationary 10 → 0) but its members read
                               # "at most one literal false", which discriminates less: val AUROC change_lane 0.735 → 0.756,
                               # stationary 0.992 → 0.977, following 1.000 → 0.999, stopping 0.960 → 0.752 (measured)
  crisp_off: 0.2               # crisp reading of a negation gate with |tanh w| < 0.2 in an ∨ pair: switched off, the pair
                               # a tautology (b ∨ ¬b) that the rules drop; 0 = DESIGN's sign(w) everywhere. Trained nets
                               # close 8–19 % of their gates below 0.1; reading them at full strength made 7 of 9 ensembles
                               # ⊥. Chosen on val (crisp-vs-soft member sign agreement, 6 types with positive members,
                               # mean): 0 → 0.60, 0.1 → 0.76, 0.2 → 0.81, 0.3 → 0.80; ⊥ ensembles 7 → 4 of 9 (measured)
  crisp_and: 0.6               # crisp reading of a pair's ∧/∨ gate: ∧ where w∧ ≥ 0.6, else ∨; 0.5 = DESIGN's argmax. An
                               # undecided pair mixes min and max, positive only where max is; its argmax ∧ made members ⊥
                               # (stationary 1, near_vru 2, turn 1). Chosen on val, 0.5 → 0.6: ⊥ ensembles 4 → 1 of 9 (left:
                               # change_lane, whose soft members are negative too); crisp-vs-soft sign agreement, mean of 8
                               # types, 0.83 → 0.87 (stationary 0.79 → 0.99); crisp AUROC near_static 0.956 → 0.989,
                               # stopping 0.933 → 0.961; 0.55 and 0.7 within 0.003 of 0.6 everywhere (measured)
  seed: 0
  device: auto                 # auto | cpu | cuda
  threads: 2                   # torch intra-op threads. `dvc repro` runs one stage at a time, and 2 threads on 2 idle cores
                               # train a type in 37 s against 46–63 s with 1 (following, turn; measured). Use 1 when stages
                               # share the cores (`dvc queue start -j 2`, a busy box): there 2 threads spin-wait in OpenMP
                               # and a step ran 3× slower than on idle cores, slower than with 1 thread (measured)
  experiment: flora            # MLflow experiment

critic:                        # neural-critic baseline (NC): a re-creation trained on the same windows
  hidden: 64
  lr: 1.0e-3
  batch_size: 64
  max_epochs: 30
  patience: 5
  max_train_windows: 2000      # positives per type; negatives are the train perturbations of data/negatives
  seed: 0
  threads: 2                   # as training.threads: 2 idle cores train a type's critic in 23–25 s against 30–32 s (following)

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
  seed: 0
  workers: 2
