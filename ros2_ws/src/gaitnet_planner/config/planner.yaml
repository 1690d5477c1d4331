# Default parameters of the planner node (ROS 2 params file). The fields and their defaults
# mirror gaitnet_planner.policies.PlannerConfig; units are SI.
planner:
  ros__parameters:
    # policy: not set here. Its default and the list of names are in
    # gaitnet_planner/registry.py (DEFAULT_POLICY, POLICIES); pass -p policy:=<name> to choose.
    # Checkpoint paths; '' = the package's models/<policy>.pt and the cost-map net that
    # policy was trained with (by sha256; models/costmap.pt for single_leg).
    costmap_model: ''
    gaitnet_model: ''
    # GaitNet: sample the action (true) or take argmax + mean duration (false).
    sample: false
    # GaitNet: exploration noise on the upsampled cost maps (single_leg never uses noise).
    noise: true
    noise_std: 0.05
    # Candidates per leg; 0 = the GaitNet checkpoint's top_k (8 for single_leg).
    top_k: 0
    # m, extra clearance from voids and patch borders beyond the foot radius (0.023 m).
    extra_margin: 0.0
    # Support filter (not in the thesis): no step for a leg whose liftoff leaves the base's
    # ground projection more than -min_support_margin m outside the other three feet.
    support_filter: false
    min_support_margin: -0.03
    # Overlap rule (not in the thesis): while a leg is in swing, GaitNet lifts a second one
    # only at commanded planar speeds of at least this, m/s; 0 = always (the thesis).
    overlap_min_speed: 0.12
    # Seed of the cost-map noise and of the action sampling.
    seed: 0
    # s, the single_leg baseline's fixed swing duration.
    swing_duration: 0.2
    # The scripted policy's pattern: crawl | diagonal | free (acyclic; gaitnet_planner.scripted).
    scripted_pattern: crawl
    # s, RobotState/HeightMap older than this -> no decision (thesis code: 0.5 s).
    stale_timeout_s: 0.5
