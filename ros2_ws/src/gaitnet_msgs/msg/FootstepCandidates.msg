# What the planner considered at one decision, for inspection (Foxglove/RViz, bags).
#
# cost_maps: the raw footstep-evaluation network output, 4 legs x 5 x 5 (leg-major,
# row = base x offset, col = base y offset, grid pitch `grid_pitch` m around the nominal
# foot), cost in [0, 1] (lower is better). Candidates are the post-processed rows given
# to the policy, no-action rows (leg = -1) included; dx, dy as in FootstepAction.

std_msgs/Header header          # stamp: sim time; frame_id 'odom'
uint64 tick
uint16 grid_size                # 5
float32 grid_pitch              # m
float32[] cost_maps             # 4 * grid_size * grid_size
int8[] leg                      # per candidate: -1 = no action, 0..3
float32[] dx                    # m
float32[] dy                    # m
float32[] cost                  # post-processed cost (upsampled, noise added)
float32[] logit                 # policy logit (0 for policies without logits)
float32[] duration              # s, the policy's swing duration for this candidate
int32 chosen                    # index of the chosen candidate, -1 if none
