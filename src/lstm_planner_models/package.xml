<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lstm_planner_models</name>
  <version>0.1.0</version>
  <description>The shipped, trained models of lstm-planner (general: maps it never saw, the
    default; paper: the paper's protocol), each with its model card, installed to
    share/lstm_planner_models/&lt;name&gt;/ where the planner node and the CLI find them.</description>
  <maintainer email="maintainers@lstm-planner.dev">lstm-planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
