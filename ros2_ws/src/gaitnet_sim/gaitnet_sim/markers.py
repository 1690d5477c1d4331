"""The terrain as a visualization_msgs/MarkerArray (odom frame) for Foxglove/RViz."""

from __future__ import annotations

from visualization_msgs.msg import Marker, MarkerArray

from gaitnet_sim.terrain import Terrain


def terrain_markers(terrain: Terrain) -> MarkerArray:
    """One CUBE per merged solid box (grey), in namespace 'terrain'; old ones deleted first."""
    out = MarkerArray()
    clear = Marker(action=Marker.DELETEALL, ns='terrain')
    clear.header.frame_id = 'odom'
    out.markers.append(clear)
    for i, box in enumerate(terrain.boxes()):
        m = Marker(ns='terrain', id=i, type=Marker.CUBE, action=Marker.ADD)
        m.header.frame_id = 'odom'
        m.pose.position.x, m.pose.position.y, m.pose.position.z = box.center
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (2 * h for h in box.half_size)
        m.color.r = m.color.g = m.color.b = 0.6
        m.color.a = 1.0
        m.frame_locked = True
        out.markers.append(m)
    return out
