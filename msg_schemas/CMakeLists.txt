cmake_minimum_required(VERSION 3.16)
project(carefulness_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TangentialVelocity.msg"
  "msg/MotionSegment.msg"
  "msg/CarefulnessLabel.msg"
  "msg/MovementAnnotation.msg"
  "msg/FlowField.msg"
  DEPENDENCIES std_msgs builtin_interfaces
)


# The ROS 2 pip wheels were built on a manylinux image, and their exported CMake targets name that
# machine's interpreter paths (/opt/python/cpXY-cpXY/include/pythonX.Y and its numpy include dir),
# which do not exist here. CMake refuses to generate with imported targets that point at missing
# directories, so remap exactly those paths to the interpreter and numpy we are building with.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
function(carefulness_fix_wheel_include_dirs)
  get_property(targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(target IN LISTS targets)
    get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT dirs)
      continue()
    endif()
    set(fixed "")
    set(changed FALSE)
    foreach(dir IN LISTS dirs)
      if(dir MATCHES "^/opt/python/cp[0-9]+-cp[0-9]+/" AND NOT EXISTS "${dir}")
        set(changed TRUE)
        if(dir MATCHES "numpy")
          list(APPEND fixed ${Python3_NumPy_INCLUDE_DIRS})
        elseif(dir MATCHES "/include/python[0-9.]+$")
          list(APPEND fixed ${Python3_INCLUDE_DIRS})
        else()
          message(FATAL_ERROR "carefulness_msgs: ${target} names the missing build-machine path ${dir}; no local equivalent is known.")
        endif()
      else()
        list(APPEND fixed "${dir}")
      endif()
    endforeach()
    if(changed)
      list(REMOVE_DUPLICATES fixed)
      set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${fixed}")
      message(STATUS "carefulness_msgs: remapped wheel build paths of ${target}")
    endif()
  endforeach()
endfunction()
carefulness_fix_wheel_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
