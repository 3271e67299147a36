"""
The ROS 2 layer: the `randvib` node, its message conversions and the `randvib ros` tools.

Only the modules that run ROS (`server`, `tools`) import rclpy; importing this package, the
conversions (`convert`), the settings (`settings`) or the command registration (`commands`)
does not.
"""
