# Ground-truth state of the Go1, published by the sim every physics tick.
#
# Frames: header.frame_id is the world frame 'odom' (REP 105, z up). The base frame is
# 'base_link' (REP 103: x forward, y left, z up), attached to the trunk.
# Units: SI (m, rad, s, N*m). Legs in order FL, FR, RL, RR; joints per leg hip, thigh, calf
# (12 joints, same order as /joint_states).

std_msgs/Header header          # stamp: sim time of this state
uint64 tick                     # physics ticks since the last reset (lockstep bookkeeping)
geometry_msgs/Pose base_pose    # base_link in odom: position m, orientation quaternion
geometry_msgs/Vector3 base_lin_vel   # base linear velocity in base_link, m/s
geometry_msgs/Vector3 base_ang_vel   # base angular velocity in base_link, rad/s
geometry_msgs/Vector3 gravity_base   # unit gravity direction in base_link (upright: 0 0 -1)
float64[12] joint_position      # rad
float64[12] joint_velocity      # rad/s
float64[12] joint_effort        # applied joint torque, N*m
float64[12] foot_position_base  # 4 x (x, y, z) foot centres in base_link, m
bool[4] foot_contact            # true when the foot geom touches the terrain
