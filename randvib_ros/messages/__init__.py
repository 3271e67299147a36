"""
Pure-Python adapters between ROS and the core.

The node's parameters (`settings`), the messages to and from core objects (`convert`) and the
node's default name (`names`). No rclpy here: only the generated message types of
`randvib_interfaces`, which import without a ROS context.
"""
