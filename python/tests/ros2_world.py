"""The world of the robot ``ros2_peer.py`` plays (no DDS here, so that the tests can import it):
the terrain whose roughness the node maps."""

import math


def terrain(x: float, y: float) -> float:
    """The peer's roughness: the RMS vertical acceleration (m/s^2) felt at (x, y)."""
    return (0.45 + 0.25 * math.sin(0.6 * x) * math.cos(0.45 * y)
            + 0.15 * math.exp(-((x - 7.0) ** 2 + (y - 3.0) ** 2) / 4.0))
