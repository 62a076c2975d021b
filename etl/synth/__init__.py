"""The synthetic generator: nuPlan-format towns and logs with real scenario tags (`flora synth`).

    etl.synth.stage         the `flora synth` stage: towns → maps, simulate → tag → log databases
    etl.synth.network       road-network types (Lane, RoadNetwork …), polylines, positions on a lane
    etl.synth.towns         the locations' styles and the builder of a town (build_network)
    etl.synth.layers        a network as the GeoPackage layers of the map writer (to_layers)
    etl.synth.traffic       the Simulation (state and step) and simulate; how its mixins compose
    etl.synth.actors        the frame clock, driver parameters, actors, Frame and SimResult
    etl.synth.lights        traffic-light plans and walk signals
    etl.synth.routes        turn plans and look-ahead along each vehicle's route
    etl.synth.driver_model  IDM, curve speed, braking for a stopping point, lane-change profile
    etl.synth.director      mixin: the ego's start, parked cars, obstacles, spawning around the ego
    etl.synth.right_of_way  mixin: entering intersections, stopping and why; connector conflicts
    etl.synth.lane_changes  mixin: MOBIL-like lane changes
    etl.synth.pedestrians   mixin: pedestrians walking and crossing; crosswalk signal guards
    etl.synth.recording     mixin: one recorded Frame
    etl.synth.tags          scenario-tag detectors on a simulated run
"""
