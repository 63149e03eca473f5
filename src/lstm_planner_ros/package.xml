<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lstm_planner_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 nodes of lstm-planner: the planner node (OccupancyGrid + PoseStamped goals
    in, nav_msgs/Path out) and the offline dataset-builder node.</description>
  <maintainer email="maintainers@lstm-planner.dev">lstm-planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>lstm_planner_core</exec_depend>
  <exec_depend>lstm_planner_msgs</exec_depend>
  <exec_depend>lstm_planner_models</exec_depend>
  <!-- Optional at run time: with it planner_node also serves Nav2's compute_path_to_pose;
       without it (no nav2_msgs importable) the node logs so once and serves the rest. -->
  <exec_depend>nav2_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
