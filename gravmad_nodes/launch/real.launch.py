"""The GravMAD graph on a real Franka Panda with a RealSense camera.

Start the drivers first (their own launch files), e.g.
    ros2 launch realsense2_camera rs_launch.py align_depth.enable:=true
    ros2 launch franka_bringup franka.launch.py robot_ip:=<ip> ...   (a joint_trajectory_controller for the arm)
then
    ros2 launch gravmad_nodes real.launch.py calibration:=/path/to/camera_pose.yaml

The topics are remapped to realsense2_camera's names (/camera/camera/... by default) and the
arm controller's JointTrajectory topic. The camera pose comes from the calibration file (see
config/camera_pose.yaml) through the camera_pose node. The gripper command is a finger-joint
JointTrajectory; a Franka hand is driven by franka_gripper's actions, which need an adapter
that this package does not ship yet.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare("gravmad_nodes")
    camera = LaunchConfiguration("camera_namespace")
    return LaunchDescription([
        DeclareLaunchArgument("camera_namespace", default_value="camera/camera",
                              description="realsense2_camera's <camera_namespace>/<camera_name>"),
        DeclareLaunchArgument("arm_command_topic", default_value="/panda_arm_controller/joint_trajectory"),
        DeclareLaunchArgument("gripper_command_topic", default_value="/panda_gripper_controller/joint_trajectory"),
        DeclareLaunchArgument("calibration", default_value=PathJoinSubstitution([share, "config", "camera_pose.yaml"]),
                              description="YAML with the camera_pose node's position and orientation"),
        DeclareLaunchArgument("checkpoint", default_value="models/gravmad_base12"),
        DeclareLaunchArgument("rviz", default_value="false"),
        Node(package="gravmad_nodes", executable="camera_pose_node", name="camera_pose", output="screen",
             parameters=[LaunchConfiguration("calibration"), {"camera_namespace": camera}]),
        Node(package="gravmad_nodes", executable="executor_node", name="executor", output="screen",
             parameters=[PathJoinSubstitution([share, "config", "executor.yaml"]),
                         {"camera_namespace": camera,
                          "scene_source": "pointcloud",  # no ground truth on a real robot
                          "arm_command_topic": LaunchConfiguration("arm_command_topic"),
                          "gripper_command_topic": LaunchConfiguration("gripper_command_topic")}]),
        Node(package="gravmad_nodes", executable="detector_node", name="detector", output="screen",
             parameters=[PathJoinSubstitution([share, "config", "detector.yaml"]),
                         {"backend": "som", "camera_namespaces": [camera]}]),  # no ground truth on a real robot
        Node(package="gravmad_nodes", executable="planner_node", name="planner", output="screen",
             parameters=[PathJoinSubstitution([share, "config", "planner.yaml"])]),
        Node(package="gravmad_nodes", executable="gravmap_node", name="gravmap", output="screen",
             parameters=[PathJoinSubstitution([share, "config", "gravmap.yaml"]),
                         {"checkpoint": LaunchConfiguration("checkpoint"), "camera_namespace": camera}]),
        Node(package="gravmad_nodes", executable="policy_node", name="policy", output="screen",
             parameters=[PathJoinSubstitution([share, "config", "policy.yaml"]),
                         {"checkpoint": LaunchConfiguration("checkpoint"), "camera_namespace": camera,
                          "check_success_service": ""}]),  # done when the plan's last sub-goal is reached
        Node(package="rviz2", executable="rviz2", name="rviz", condition=IfCondition(LaunchConfiguration("rviz")),
             arguments=["-d", PathJoinSubstitution([share, "rviz", "gravmad.rviz"])]),
    ])
