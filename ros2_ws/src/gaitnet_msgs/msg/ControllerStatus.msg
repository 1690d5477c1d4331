# Controller status, published every `status_period_ticks` control ticks (default 40 =
# every planner tick at 1 kHz / 25 Hz, right after the command for that tick), so the
# planner sees the swing state of exactly the tick it plans on (lockstep determinism).
#
# Legs in order FL, FR, RL, RR. Times in s, solve times in ms.

uint8 MODE_STANDUP = 0          # rising from the sim's initial pose
uint8 MODE_STAND = 1            # standing, not accepting footstep actions yet
uint8 MODE_WALK = 2             # accepting footstep actions
uint8 MODE_DAMPING = 3          # safe mode: joint damping only (stale/NaN input, tilt)

std_msgs/Header header
uint64 tick                     # the control tick (= physics tick of the state) reported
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
