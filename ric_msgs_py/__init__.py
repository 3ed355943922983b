"""The wire contract between the nodes: topic names, QoS, joint names, conversions.

Only standard interfaces (sensor_msgs, geometry_msgs, std_msgs, diagnostic_msgs,
rosgraph_msgs) are used; this package gives them their meaning. Nodes and tests import
names from here instead of repeating strings.
"""

from .contract import *  # noqa: F401,F403
