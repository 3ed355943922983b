# What every interface package under interfaces/ shares: find the ROS 2 packages installed
# in the Python environment that builds it, and repair what their CMake exports get wrong.
#
# The environment (a venv) is the ament prefix: the registry's ROS 2 wheels install their
# share/, lib/ and include/ folders there. Its path is the building Python's sys.prefix.

if(NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE "${Python_EXECUTABLE}")
endif()
if(NOT Python3_EXECUTABLE)
  message(FATAL_ERROR "interfaces: no Python interpreter given (pip sets Python3_EXECUTABLE)")
endif()
execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c "import sys; print(sys.prefix)"
  OUTPUT_VARIABLE RIC_ENV_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE
  COMMAND_ERROR_IS_FATAL ANY)

# The type supports (C, C++, Fast DDS, introspection, Python) are found through the ament
# index, which is read from AMENT_PREFIX_PATH at configure time.
set(ENV{AMENT_PREFIX_PATH} "${RIC_ENV_PREFIX}")
list(PREPEND CMAKE_PREFIX_PATH "${RIC_ENV_PREFIX}")

# ric_find_interfaces(pkg...): find_package() each dependency, then drop from every imported
# target the include directories that do not exist on this machine (the wheels' exported
# targets name the Python include folders of the machine that built them, which CMake
# refuses when a target links against them).
function(ric_drop_missing_includes)
  get_property(targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(target IN LISTS targets)
    get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT dirs)
      continue()
    endif()
    set(kept "")
    foreach(dir IN LISTS dirs)
      if(dir MATCHES "^\\$<" OR EXISTS "${dir}")
        list(APPEND kept "${dir}")
      endif()
    endforeach()
    set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
  endforeach()
endfunction()

macro(ric_find_interfaces)
  foreach(dep ${ARGN})
    find_package(${dep} REQUIRED)
  endforeach()
  ric_drop_missing_includes()
endmacro()
