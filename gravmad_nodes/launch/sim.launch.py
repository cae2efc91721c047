"""The GravMAD graph in simulation: the PyBullet sim bridge stands in for the camera and the arm.

    ros2 launch gravmad_nodes sim.launch.py task:=open_drawer variation:=0 seed:=0 rviz:=true

Without a ROS install, `gravmad-bringup --graph sim` starts the same nodes.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    def config(package: str, name: str) -> PathJoinSubstitution:
        return PathJoinSubstitution([FindPackageShare(package), "config", name])

    return LaunchDescription([
        DeclareLaunchArgument("task", default_value="open_drawer", description="gravmad-sim list names them"),
        DeclareLaunchArgument("variation", default_value="0"),
        DeclareLaunchArgument("seed", default_value="0"),
        DeclareLaunchArgument("scene_source", default_value="pointcloud",
                              description="executor collision scene: pointcloud, ground_truth or none"),
        DeclareLaunchArgument("rviz", default_value="false"),
        Node(package="sim_bridge", executable="bridge_node", name="sim_bridge", output="screen",
             parameters=[config("sim_bridge", "sim_bridge.yaml"),
                         {"task": LaunchConfiguration("task"),
                          "variation": LaunchConfiguration("variation"),
                          "seed": LaunchConfiguration("seed")}]),
        Node(package="gravmad_nodes", executable="executor_node", name="executor", output="screen",
             parameters=[config("gravmad_nodes", "executor.yaml"),
                         {"scene_source": LaunchConfiguration("scene_source")}]),
        Node(package="rviz2", executable="rviz2", name="rviz", condition=IfCondition(LaunchConfiguration("rviz")),
             arguments=["-d", PathJoinSubstitution([FindPackageShare("gravmad_nodes"), "rviz", "gravmad.rviz"])]),
    ])
