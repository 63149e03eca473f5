# Test-only stand-in build of nav2_msgs holding just ComputePathToPose.action (Jazzy interface).
# test/nav2_workspace.py copies this directory into a scratch workspace and builds it there.
cmake_minimum_required(VERSION 3.8)
project(nav2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/ComputePathToPose.action"
  DEPENDENCIES builtin_interfaces geometry_msgs nav_msgs action_msgs
)

# ROS 2 from PyPI wheels: some exported targets carry the wheel builder's include dirs
# (/opt/python/...); point them at this interpreter's headers (a no-op on a ROS install).
# The same fix as src/lstm_planner_msgs/CMakeLists.txt.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
function(_fix_wheel_includes)
  get_property(_targets DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} PROPERTY IMPORTED_TARGETS)
  foreach(_target ${_targets})
    get_target_property(_inc ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_inc AND "${_inc}" MATCHES "/opt/python/")
      set_target_properties(${_target} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endforeach()
endfunction()
_fix_wheel_includes()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
