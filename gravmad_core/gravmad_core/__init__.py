"""GravMAD core: the method as a ROS-free library shared by every node and tool."""

__version__ = "0.1.0"
