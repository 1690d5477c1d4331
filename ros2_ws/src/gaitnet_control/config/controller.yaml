# Default parameters of the controller node (ROS 2 params file).
# Same names, units and defaults as gaitnet_control.controller.ControllerConfig.
controller:
  ros__parameters:
    # s, period of step() (= the physics step here)
    control_dt: 0.001
    # control ticks per MPC solve; MPC step dt = this * control_dt
    mpc_period_ticks: 25
    # MPC steps (0.25 s at the defaults)
    mpc_horizon: 10
    # MPC state weights [roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz]; Cheetah's values
    # except larger roll/pitch, position and velocity weights suited to Go1's slow gaits.
    mpc_weights: [5.0, 5.0, 10.0, 10.0, 10.0, 50.0, 0.1, 0.1, 0.3, 1.0, 1.0, 1.0]
    # force regularisation (about the equal weight split), 1/N^2
    mpc_alpha: 1.0e-05
    # set up all OSQP sizes at construction (no later stalls)
    mpc_prepare_solvers: true
    # QP solver of the MPC (gaitnet_control.mpc.SOLVERS)
    mpc_solver: daqp
    # friction coefficient of the MPC's friction pyramid
    mu: 0.4
    # N, minimum stance normal force
    f_min: 0.0
    # N, maximum stance normal force
    f_max: 150.0
    # m, trunk origin above the terrain under the stance feet
    body_height: 0.28
    # m, how far a loaded foot sphere sinks into the ground (the MJCF's soft foot contact):
    # used to estimate the ground from the feet when no height map or function is known.
    contact_sink: 0.002
    # m, how far the integrated xy target may lead the body
    position_lead_limit: 0.05
    # rad, how far the integrated yaw target may lead the body
    yaw_lead_limit: 0.2
    # s without any leg in swing after which the body holds over its support
    idle_hold_time: 0.5
    # m, how far the xy target may then lead the centroid of the feet
    support_lead_limit: 0.05
    # m, swing apex above the higher of lift-off and target
    swing_height: 0.06
    # N/m, Cartesian, world
    swing_kp: [1000.0, 1000.0, 1000.0]
    # N*s/m, Cartesian, world
    swing_kd: [20.0, 20.0, 20.0]
    # share of the MJCF joint damping fed forward
    swing_damping_compensation: 1.0
    # N*m*s/rad, extra joint damping on stance legs
    stance_joint_kd: 0.0
    # Stance hold (0, 0 = off): N/m and N*s/m of a horizontal spring-damper pulling each
    # stance foot back to its touchdown spot (docs/RESULTS.md, "The stance hold")
    stance_hold_kp: 400.0
    stance_hold_kd: 20.0
    # s a stance foot may read no contact before it counts as unloaded; lifting a loaded
    # foot must then leave three loaded feet or a loaded diagonal pair (0 = off, the
    # default: it costs the shipped GaitNet episodes; docs/RESULTS.md, "Contact loss")
    contact_loss_time: 0.0
    # also drop unloaded feet from the MPC and hold them at their stance spots with the
    # swing gains (measured worse; for experiments)
    contact_loss_replan: false
    # m below the ground under its spot an unloaded stance foot is pulled to with
    # contact_loss_replan (it reaches down for the ground a swing ended above)
    contact_reach: 0.01
    # m, ground further below the spot than this is a void: the foot stays at its spot
    contact_reach_max: 0.05
    # s, joint interpolation to the stand pose
    standup_duration: 0.5
    # N*m/rad, joint PD during STANDUP
    standup_kp: 100.0
    # N*m*s/rad, joint PD during STANDUP
    standup_kd: 3.0
    # s in STAND before WALK is entered automatically
    walk_settle_time: 0.5
    # s, state older than this -> DAMPING
    hold_timeout: 0.02
    stale_timeout: 0.25
    stale_wall_timeout: 1.0
    # rad, |roll| or |pitch| beyond this -> DAMPING (latched)
    tilt_limit: 0.8
    mpc_failure_limit: 10
    # N*m*s/rad, joint damping in DAMPING mode
    damping_kd: 2.0
    # m, largest |dx|, |dy| of a footstep action
    max_offset: 0.25
    # s, shortest swing of a footstep action
    min_duration: 0.1
    # s, longest swing of a footstep action
    max_duration: 0.3
    # legs in swing at once
    max_swing_legs: 2
    # legs that must stay in stance
    min_stance_legs: 2
    # contact after this swing fraction ends the swing
    early_contact_phase: 0.6
    # m, target height when no height map is known
    default_ground_height: 0.0
    # N*m, |tau| clamp (also clamped to the MJCF ctrlrange)
    torque_limit: 45.43
