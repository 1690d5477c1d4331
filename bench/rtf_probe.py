"""A listener that times a running graph from outside: sim time over wall time between the
second and the last /odom it receives (the sim publishes /odom at tools_rate, stamped with
the sim time). The demo bench runs it beside each demo, old or new, so that both sides are
timed by the same code, start-up excluded.

    python -m bench.rtf_probe OUT.json     # until SIGINT/SIGTERM; then writes OUT.json
"""

from __future__ import annotations

import json
from pathlib import Path
import signal
import sys
import time


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print('usage: python -m bench.rtf_probe OUT.json', file=sys.stderr)
        return 2
    out = Path(argv[0])
    from nav_msgs.msg import Odometry
    import rclpy

    # (sim time, wall time) of the second /odom and the newest (the first, of tick 0, goes
    # out before the sim's first wait for a command)
    seen: list[tuple[float, float]] = []
    count = [0]

    def on_odom(m: Odometry) -> None:
        entry = (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, time.monotonic())
        count[0] += 1
        if count[0] < 2:
            return
        if len(seen) < 2:
            seen.append(entry)
        else:
            seen[1] = entry

    def stop(_signum: int, _frame) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    rclpy.init()
    node = rclpy.create_node('bench_rtf_probe')
    node.create_subscription(Odometry, '/odom', on_odom, 100)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        result = {'messages_first_last': seen}
        if len(seen) == 2 and seen[1][1] > seen[0][1]:
            result['real_time_factor'] = (seen[1][0] - seen[0][0]) / (seen[1][1] - seen[0][1])
            result['sim_s'] = seen[1][0] - seen[0][0]
        out.write_text(json.dumps(result))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
