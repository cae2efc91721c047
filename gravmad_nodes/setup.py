from glob import glob

from setuptools import find_packages, setup

package_name = "gravmad_nodes"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/rviz", glob("rviz/*.rviz")),
    ],
    install_requires=["setuptools", "gravmad-core", "mcap", "rosbags"],
    zip_safe=True,
    maintainer="GravMAD-ROS developers",
    maintainer_email="dev@gravmad-ros.org",
    description="GravMAD ROS 2 nodes: detector, planner, GravMap, policy and executor.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "detector_node = gravmad_nodes.detector_node:main",
            "planner_node = gravmad_nodes.planner_node:main",
            "gravmap_node = gravmad_nodes.gravmap_node:main",
            "policy_node = gravmad_nodes.policy_node:main",
            "executor_node = gravmad_nodes.executor_node:main",
            "camera_pose_node = gravmad_nodes.camera_pose_node:main",
            "recorder_node = gravmad_nodes.recorder_node:main",
            "gravmad-bringup = gravmad_nodes.bringup:main",
            "gravmad-bag = gravmad_nodes.bags:main",
        ],
    },
)
