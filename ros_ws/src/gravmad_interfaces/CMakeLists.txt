cmake_minimum_required(VERSION 3.8)
project(gravmad_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(diagnostic_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/DetectedObject.msg"
  "msg/SceneContext.msg"
  "msg/SubGoal.msg"
  "msg/Keypose.msg"
  "msg/StageTiming.msg"
  "srv/Detect.srv"
  "srv/Plan.srv"
  "srv/MakeGravMap.srv"
  "srv/ResetTask.srv"
  "srv/CheckSuccess.srv"
  "action/ExecuteKeypose.action"
  "action/RunEpisode.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs action_msgs diagnostic_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
