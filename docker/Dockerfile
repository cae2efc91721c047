# GravMAD-ROS on a real ROS 2 Jazzy install: colcon builds the workspace, so
# `ros2 run gravmad_nodes <node>` and `ros2 launch` work. This image cannot be built on
# the project's development machines (no Docker engine there); it is kept for users.
FROM ros:jazzy-ros-base

ENV DEBIAN_FRONTEND=noninteractive PIP_BREAK_SYSTEM_PACKAGES=1
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-colcon-common-extensions git \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/gravmad
COPY requirements/ requirements/
# torch first and alone (CPU build), so nothing that depends on it pulls a CUDA build.
RUN pip3 install --index-url https://download.pytorch.org/whl/cpu -r requirements/torch.txt
# The ROS packages and colcon come from apt in this image; the rest of the stack from PyPI.
RUN grep -vE '^(ros-jazzy|catkin_pkg|colcon)' requirements/base.txt > /tmp/requirements-noros.txt \
    && pip3 install -r /tmp/requirements-noros.txt

COPY . .
RUN pip3 install --no-deps -e gravmad_core
RUN . /opt/ros/jazzy/setup.sh && cd ros_ws && colcon build --symlink-install

RUN echo 'source /opt/ros/jazzy/setup.bash && source /opt/gravmad/ros_ws/install/setup.bash' >> /root/.bashrc
CMD ["bash"]
