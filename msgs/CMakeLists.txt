cmake_minimum_required(VERSION 3.8)
project(gridsentry_msgs)

find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GridInfo.msg"
  "msg/GridTelemetry.msg"
  "msg/GridAction.msg"
  "msg/Candidate.msg"
  "msg/Recommendation.msg"
  "msg/GridEvent.msg"
  "msg/NodeStatus.msg"
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
