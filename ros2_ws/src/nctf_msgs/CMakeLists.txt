cmake_minimum_required(VERSION 3.8)
project(nctf_msgs)

find_package(ament_cmake REQUIRED)

# What the project loads: rclpy over rmw_fastrtps_cpp. The Python types' extension module
# imports nctf_msgs_s__rosidl_typesupport_c only; rosidl_typesupport_c dispatches to the
# C typesupports: rosidl_typesupport_fastrtps_c (serialisation) and
# rosidl_typesupport_introspection_c, which rmw_fastrtps_cpp needs too, for the type
# object it registers with each type (without it, creating a publisher fails: "failed
# to register type object with incompatible type"). Nobody loads the rest of what
# rosidl_default_generators builds: the C++ types, their typesupport, fastrtps and
# introspection libraries, and the Python extension modules of the two C typesupports;
# that was most of this package's build time. The .msg/.srv/.idl files (ros2 interface,
# rosbags) and the type hashes are installed either way.
# -DNCTF_MSGS_ALL_TYPESUPPORTS=ON builds everything, for C++ nodes using these types.
option(NCTF_MSGS_ALL_TYPESUPPORTS
  "build every rosidl generator and typesupport found, not only what rclpy on rmw_fastrtps_cpp loads" OFF)
find_package(rosidl_default_generators REQUIRED)
if(NOT NCTF_MSGS_ALL_TYPESUPPORTS)
  set(_nctf_msgs_generators rosidl_generator_type_description rosidl_generator_c
    rosidl_typesupport_fastrtps_c rosidl_typesupport_introspection_c rosidl_typesupport_c
    rosidl_generator_py)
  set(_kept "")  # registered extensions are "package:cmake file", in their order
  set(_names "")
  foreach(_ext ${AMENT_EXTENSIONS_rosidl_generate_idl_interfaces})
    string(REPLACE ":" ";" _parts "${_ext}")
    list(GET _parts 0 _pkg)
    if(_pkg IN_LIST _nctf_msgs_generators)
      list(APPEND _kept "${_ext}")
      list(APPEND _names "${_pkg}")
    endif()
  endforeach()
  set(AMENT_EXTENSIONS_rosidl_generate_idl_interfaces ${_kept})
  message(STATUS "nctf_msgs: generating only ${_names} (NCTF_MSGS_ALL_TYPESUPPORTS=ON: all)")
  # rosidl_generator_py builds one extension module per C typesupport in the ament
  # index; the message modules import only the rosidl_typesupport_c one
  macro(rosidl_generator_py_get_typesupports TYPESUPPORT_IMPLS)
    set(${TYPESUPPORT_IMPLS} rosidl_typesupport_c)
  endmacro()
endif()

find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

# Every definition under msg/ and srv/ is generated; a new file is picked up on the next
# configure (CONFIGURE_DEPENDS), and a broken one fails the build.
file(GLOB _msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
file(GLOB _srv_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv")
list(SORT _msg_files)
list(SORT _srv_files)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  ${_srv_files}
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
