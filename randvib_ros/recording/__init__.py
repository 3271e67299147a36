"""
MCAP logs in rosbag2's layout: writing, reading and replay scheduling (mcap only, no rclpy).

A log is one `.mcap` file, or numbered files split by size or time. Files follow the MCAP
`ros2` profile as rosbag2's MCAP storage plugin writes them: schema encoding `ros2msg` with
the full .msg text (nested definitions after `====` delimiter lines), message encoding
`cdr`, ROS topic names and type names, `offered_qos_profiles` in each channel's metadata.
The node (`randvib_ros.node`) hands the writer the CDR bytes it sends; this package never
serialises a message itself.

Modules: `layout` (names, QoS strings, the `randvib` metadata record), `writer` (chunked,
compressed, flushed on a time budget or per message, split, fault-tolerant), `reader` (clean
or crashed files, decoding with `mcap-ros2-support`, summaries), `replay` (original timing,
rate).
"""
