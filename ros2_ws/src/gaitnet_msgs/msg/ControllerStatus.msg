# Controller status, published at the controller status rate (default 50 Hz).
#
# Legs in order FL, FR, RL, RR. Times in s, solve times in ms.

uint8 MODE_STANDUP = 0          # rising from the sim's initial pose
uint8 MODE_STAND = 1            # standing, not accepting footstep actions yet
uint8 MODE_WALK = 2             # accepting footstep actions
uint8 MODE_DAMPING = 3          # safe mode: joint damping only (stale/NaN input, tilt)

std_msgs/Header header
uint8 mode
string mode_reason              # why the controller is in this mode
bool[4] in_swing
float32[4] swing_remaining      # s, 0 for stance legs
float32 mpc_solve_ms            # last MPC build + solve time
float32 mpc_solve_ms_p99        # over the last status window
uint32 accepted_actions
uint32 rejected_actions
string last_reject_reason
uint32 overruns                 # ticks whose compute exceeded the tick period
