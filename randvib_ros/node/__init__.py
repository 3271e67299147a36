"""
The ROS 2 layer: the code that talks to rclpy.

The `randvib` node (`server`, `executor`, `recorder`), the clients of a node (`client`), the
graph queries of the `randvib ros` tools (`graph`) and `randvib bag record|replay`
(`bag_ros`). The pure-Python adapters it uses are in `randvib_ros.messages`.
"""
