cmake_minimum_required(VERSION 3.8)
project(boxpush_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

# Keep this list in step with msg/ and srv/ (the Rust crate embeds the same files).
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/BoxState.msg"
  "msg/PushChoice.msg"
  "msg/RotationEvent.msg"
  "msg/EntropyRow.msg"
  "msg/EntropyReport.msg"
  "msg/AgentDecision.msg"
  "msg/LockstepStatus.msg"
  "srv/ResetWorld.srv"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
