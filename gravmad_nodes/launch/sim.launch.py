"""The GravMAD graph in simulation: the PyBullet sim bridge stands in for the camera and the arm.

The bridge publishes the simulated time on /clock; every other node runs with use_sim_time, so
its waits on the world (arrival, the gripper, fresh frames) count simulated time.

    ros2 launch gravmad_nodes sim.launch.py task:=open_drawer variation:=0 seed:=0 checkpoint:=models/gravmad_base12
    ros2 topic pub --once /task_instruction std_msgs/String "data: 'open the bottom drawer'"  (latched QoS)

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

    sim_time = {"use_sim_time": True}  # the bridge's /clock; the bridge itself keeps the steady clock

    return LaunchDescription([
        DeclareLaunchArgument("task", default_value="open_drawer", description="gravmad-sim list names them"),
        DeclareLaunchArgument("variation", default_value="0"),
        DeclareLaunchArgument("seed", default_value="0"),
        DeclareLaunchArgument("scene_source", default_value="pointcloud",
                              description="executor collision scene: pointcloud, ground_truth or none"),
        DeclareLaunchArgument("checkpoint", default_value="models/gravmad_base12",
                              description="the GravMAD policy checkpoint folder"),
        DeclareLaunchArgument("detector", default_value="manual", description="manual (ground truth) or som"),
        DeclareLaunchArgument("rviz", default_value="false"),
        Node(package="sim_bridge", executable="bridge_node", name="sim_bridge", output="screen",
             parameters=[config("sim_bridge", "sim_bridge.yaml"),
                         {"task": LaunchConfiguration("task"),
                          "variation": LaunchConfiguration("variation"),
                          "seed": LaunchConfiguration("seed")}]),
        Node(package="gravmad_nodes", executable="executor_node", name="executor", output="screen",
             parameters=[config("gravmad_nodes", "executor.yaml"), sim_time,
                         {"scene_source": LaunchConfiguration("scene_source")}]),
        Node(package="gravmad_nodes", executable="detector_node", name="detector", output="screen",
             parameters=[config("gravmad_nodes", "detector.yaml"), sim_time,
                         {"backend": LaunchConfiguration("detector")}]),
        Node(package="gravmad_nodes", executable="planner_node", name="planner", output="screen",
             parameters=[config("gravmad_nodes", "planner.yaml"), sim_time]),
        Node(package="gravmad_nodes", executable="gravmap_node", name="gravmap", output="screen",
             parameters=[config("gravmad_nodes", "gravmap.yaml"), sim_time,
                         {"checkpoint": LaunchConfiguration("checkpoint")}]),
        Node(package="gravmad_nodes", executable="policy_node", name="policy", output="screen",
             parameters=[config("gravmad_nodes", "policy.yaml"), sim_time,
                         {"checkpoint": LaunchConfiguration("checkpoint")}]),
        Node(package="rviz2", executable="rviz2", name="rviz", condition=IfCondition(LaunchConfiguration("rviz")),
             parameters=[sim_time],
             arguments=["-d", PathJoinSubstitution([FindPackageShare("gravmad_nodes"), "rviz", "gravmad.rviz"])]),
    ])
