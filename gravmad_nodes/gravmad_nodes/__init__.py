"""GravMAD ROS 2 nodes: thin transport adapters over gravmad_core."""
