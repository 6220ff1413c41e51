cmake_minimum_required(VERSION 3.8)
project(rhex_flip_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/MotorDuty.msg"
  "msg/HipTorque.msg"
  "msg/Attitude.msg"
  "msg/ToeContact.msg"
  "msg/FlipState.msg"
  "msg/BodyState.msg"
  "srv/ResetSim.srv"
  "action/SelfRight.action"
  DEPENDENCIES std_msgs geometry_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
