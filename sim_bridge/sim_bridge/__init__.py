"""PyBullet stand-in for the RealSense camera and the Franka Panda, and the GravMAD task suite."""
