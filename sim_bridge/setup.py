from glob import glob

from setuptools import find_packages, setup

package_name = "sim_bridge"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools", "gravmad-core", "gravmad-nodes"],
    zip_safe=True,
    maintainer="GravMAD-ROS developers",
    maintainer_email="dev@gravmad-ros.org",
    description="PyBullet world, GravMAD tasks, scripted experts, demo recording and the ROS 2 bridge.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "gravmad-sim = sim_bridge.cli:main",
            "bridge_node = sim_bridge.bridge_node:main",
        ],
    },
)
