# One decision of the planner (25 Hz): swing a leg to a new foothold, or do nothing.
#
# dx, dy are offsets (m) from the leg's nominal foot position in the yaw-aligned base frame
# (base_link rotated by yaw only; x forward, y left). The controller pins the target in
# odom when the swing starts and executes the swing in swing_duration seconds.

int8 NO_ACTION = -1

std_msgs/Header header          # stamp: sim time of the state the decision used
uint64 tick                     # physics tick of that state (lockstep bookkeeping)
int8 leg                        # -1 = no action; 0..3 = FL, FR, RL, RR
float32 dx                      # m
float32 dy                      # m
float32 swing_duration          # s, accepted range 0.1 .. 0.3
geometry_msgs/Point target_world  # resolved foothold in odom (informational), m
float32 probability             # policy probability of this action (1 for deterministic)
