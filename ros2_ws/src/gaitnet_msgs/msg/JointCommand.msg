# Joint-level command from the controller to the sim, 1 kHz.
#
# The sim applies tau = kp * (position - q) + kd * (velocity - qd) + effort per joint,
# clamped to the actuator limits, until the next command. Joint order as RobotState.
# Units: rad, rad/s, N*m/rad, N*m*s/rad, N*m. Every array must have 12 finite values.

std_msgs/Header header          # stamp: sim time of the state this command answers
uint64 tick                     # physics tick of that state (lockstep: the sim steps on it)
float64[] position
float64[] velocity
float64[] kp
float64[] kd
float64[] effort
