cmake_minimum_required(VERSION 3.20)
project(randvib_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)

# Interface files, relative to this folder. Sweep.action uses SweepResult.msg.
set(randvib_interface_files
  "msg/ComponentResult.msg"
  "msg/ModelInfo.msg"
  "msg/SweepResult.msg"
  "srv/EvaluateAssembly.srv"
  "srv/EvaluateComponent.srv"
  "action/Sweep.action"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${randvib_interface_files}
  DEPENDENCIES builtin_interfaces
)

# Work-around for the ROS 2 wheels on PyPI: their exported *__rosidl_generator_py targets
# (builtin_interfaces::builtin_interfaces__rosidl_generator_py, ...) carry the wheel-build
# host's include folders (/opt/python/cp311-cp311/include/python3.11 and its numpy), so
# generation stops with "includes non-existent path". Point them at this Python's and
# NumPy's include folders instead. Harmless with a regular ROS install (same folders).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
get_directory_property(_randvib_imported_targets IMPORTED_TARGETS)
foreach(_target IN LISTS _randvib_imported_targets)
  if(_target MATCHES "__rosidl_generator_py$")
    set_target_properties(${_target} PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
