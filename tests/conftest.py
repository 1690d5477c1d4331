"""Test-suite isolation for ROS: one DDS domain per pytest run, localhost discovery only.

Set before any rclpy import so every node (in-process or subprocess) of this run lands in
the same private domain and never talks to another run or to a user's graph.
"""

from __future__ import annotations

import os
import random

os.environ['ROS_DOMAIN_ID'] = str(random.Random(os.getpid()).randint(1, 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('MUJOCO_GL', 'egl')
