"""A robot state publisher for any URDF: the link frames of a robot as tf2 transforms, from
its description and its /joint_states (:mod:`.core` the ROS-free kinematics, :mod:`.node`
the rclpy node, ``ric state-publisher`` or ``python -m ric_state_publisher``)."""
