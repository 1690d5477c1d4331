# Default parameters of the sim node: the simulator core's SimConfig, flattened.
# Nested groups become dotted ROS parameter names (terrain.kind, heightmap.rows, ...).
# Keep in step with gaitnet_sim.sim.SimConfig (tests/sim/test_params.py checks it).
sim:
  ros__parameters:
    physics_dt: 0.001              # s, physics step (1 kHz)
    episode_duration: 20.0         # s, time_out after this
    default_kd: 1.0                # N*m*s/rad, joint damping before the first valid command
    command_timeout: 0.05          # s sim time without a new valid command -> joint damping
                                   # (no feed-forward) until the next one; 0 = hold forever
    init_joint_pos: [0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8, 0.0, 0.9, -1.8]  # rad
    spawn_clearance: 0.002         # m, lowest foot above the platform at reset
    init_yaw_range: 0.0            # rad, reset yaw uniform in +-this (0: face +x)
    init_xy_range: 0.0             # m, reset base x, y uniform in +-this (thesis code: 0.1)
    init_joint_scale: [1.0, 1.0]   # reset joints = init_joint_pos x U(lo, hi) each (thesis: 0.45-0.55)
    visual_meshes: false           # keep the Go1 visual meshes in the model (viewers)
    foot_solimp: [0.9, 0.95, 0.001, 0.5, 2.0]  # foot contact impedance: stiff (~1 mm sink);
                                   # [0.015, 1.0, 0.031, 0.5, 2.0] = the MJCF's soft feet
    terrain:
      kind: strip                  # flat | strip | curriculum
      void_density: 0.0            # fraction of holes among eligible cells, [0, 0.6] (strip)
      cell_size: 0.125             # m, grid square side
      void_depth: 0.5              # m, hole depth (hole floor at z = -void_depth)
      platform_length: 1.0         # m, solid spawn platform side
      strip_length: 6.0            # m, strip length along +x, platform included
      strip_width: 1.0             # m, strip width along y
      level: 0                     # curriculum level, [0, n_levels - 1]
      n_levels: 10                 # curriculum levels
      tile_size: 4.0               # m, curriculum tile side
      border_width: 0.5            # m, solid ring around the curriculum tile
      max_void_density: 0.4        # void density of the last curriculum level
      flat_size: 20.0              # m, side of the flat square
      seed: 0                      # hole layout seed
    heightmap:
      rows: 25                     # cells along yaw-aligned base x
      cols: 25                     # cells along yaw-aligned base y
      resolution: 0.015            # m per cell
      source_height: 1000.0        # m, ray origin above the base
      method: grid                 # rays traced through the terrain grid, or 'rays' (MuJoCo)
    termination:
      max_tilt: 1.0                # rad, bad_orientation above this base tilt
      min_base_height: 0.12        # m, root_height_below_minimum below this base z
      foot_void_margin: 0.02       # m, foot_in_void: foot centre below -(0.023 + this)
      out_of_bounds_buffer: 0.0    # m, terrain_out_of_bounds this far inside the task area
      enabled: [time_out, bad_orientation, root_height_below_minimum, terrain_out_of_bounds,
                foot_in_void]
