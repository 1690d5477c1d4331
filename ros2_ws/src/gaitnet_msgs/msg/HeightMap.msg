# Terrain height patches around each leg's nominal foot position (ray casts), 25 Hz.
#
# One patch per leg (FL, FR, RL, RR), each rows x cols cells of `resolution` metres,
# centred on the leg's nominal foot position and aligned with the yaw-aligned base frame
# (base_link rotated by yaw only). Cell (r, c) of leg l sits at
#   center[l] + R(yaw) * ((r - (rows-1)/2) * resolution, (c - (cols-1)/2) * resolution)
# in odom. heights are world z in m, row-major, leg-major (4 * rows * cols values).
# A void (hole) cell is marked valid = 0; its height is the void floor that the ray hit.

std_msgs/Header header          # stamp: sim time; frame_id 'odom'
uint64 tick                     # physics tick of the scan
uint16 rows
uint16 cols
float64 resolution              # m per cell
float64 yaw                     # rad, base yaw used to orient the patches
geometry_msgs/Point[4] center   # patch centres in odom (z unused, 0), m
float32[] heights               # 4 * rows * cols, m
uint8[] valid                   # 4 * rows * cols, 1 = solid support, 0 = void
