# ponnet_msgs: the ponnet-ros2 node's interfaces as a ROS 2 package, so ROS tools know them
# (`ros2 topic echo /ponnet/collision_risk`). Copy or link this folder into a colcon
# workspace's src/ and `colcon build --packages-select ponnet_msgs`.
cmake_minimum_required(VERSION 3.8)
project(ponnet_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CollisionRisk.msg"
  "msg/PlacingRequest.msg"
  DEPENDENCIES std_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
