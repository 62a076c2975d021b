"""The closed-loop planner that the scorers drive (docs/method.md §6).

    proposals  candidate trajectories (PDM-style IDM along the centre line, the
               acceleration–time sampler) and `EgoState`
    bicycle    the ego's kinematic bicycle model (wheelbase, steering range, one step)
    tracker    the controller that tracks the chosen proposal: steering-rate and jerk limits
    agents     the reactive agents of CLS-R (IDM vehicles along their logged paths)
    simulator  the closed loop (`simulate`, `SimConfig`, `Rollout`, `CandidateScorer`)
"""
