<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>randvib_ros</name>
  <version>0.1.0</version>
  <description>Random-vibration loads on flight equipment by the coupled modal method: an
    equipment-load analysis node, its command line and MCAP logs.</description>
  <maintainer email="randvib@example.com">randvib_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rclpy_action</exec_depend>
  <exec_depend>randvib_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <!-- The linter is ruff (pyproject.toml: the pycodestyle, pyflakes and pydocstyle rules),
       run by `make test`; no ament_flake8 or ament_pep257 tests run the same checks again. -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
