# Loaded by `make setup` (through -DCMAKE_PROJECT_INCLUDE=...) when the interface package is
# built with plain cmake against the PyPI ROS 2 wheels in .venv/, and by `make colcon-test`
# (colcon build --cmake-args -DCMAKE_PROJECT_INCLUDE=...) with that venv as the underlay. A
# colcon build against an apt-installed ROS 2 does not use this file.
#
# Why: the message wheels (std_msgs, trajectory_msgs, builtin_interfaces, ...) were built in a
# manylinux container whose Python lived under /opt/python/cp311-cp311. Their exported targets
# `<pkg>::<pkg>__rosidl_generator_py` carry that container's folders in
# INTERFACE_INCLUDE_DIRECTORIES:
#     /opt/python/cp311-cp311/include/python3.11
#     /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include
# Neither exists on this machine, and cmake refuses to generate ("Imported target ... includes
# non-existent path"). Nothing may be created outside the repository, so instead of creating
# that folder we rewrite the property of each imported target, at the end of the configure
# step, onto the real folders of the venv's interpreter (Python3_EXECUTABLE): its Python
# headers and its numpy headers. Each rewrite is reported with message(STATUS) in the log, and
# any other /opt/python path that is left is a hard error rather than a silent pass.
include_guard(GLOBAL)

set(TOTP_FOREIGN_PYTHON_PREFIX "/opt/python/cp311-cp311")

if(NOT Python3_EXECUTABLE)
  # Not given (a colcon build from an active venv): the venv's interpreter (VIRTUAL_ENV comes
  # first for FindPython3), kept in the cache so that rosidl's own find_package(Python3) agrees.
  find_package(Python3 COMPONENTS Interpreter)
  if(NOT Python3_Interpreter_FOUND)
    message(FATAL_ERROR "venv_foreign_python_include.cmake: no Python 3 found; activate the "
                        "venv or pass -DPython3_EXECUTABLE=<venv python>")
  endif()
  set(Python3_EXECUTABLE "${Python3_EXECUTABLE}" CACHE FILEPATH "the venv's Python" FORCE)
endif()

execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c "import sysconfig; print(sysconfig.get_paths()['include'])"
  OUTPUT_VARIABLE TOTP_PYTHON_INCLUDE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _totp_rc)
if(NOT _totp_rc EQUAL 0 OR NOT EXISTS "${TOTP_PYTHON_INCLUDE_DIR}/Python.h")
  message(FATAL_ERROR "venv_foreign_python_include.cmake: no Python.h under '${TOTP_PYTHON_INCLUDE_DIR}' "
                      "(the Python development headers of ${Python3_EXECUTABLE} are needed)")
endif()

execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
  OUTPUT_VARIABLE TOTP_NUMPY_INCLUDE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _totp_rc)
if(NOT _totp_rc EQUAL 0 OR NOT IS_DIRECTORY "${TOTP_NUMPY_INCLUDE_DIR}")
  message(FATAL_ERROR "venv_foreign_python_include.cmake: numpy is not importable by ${Python3_EXECUTABLE}")
endif()

message(STATUS "totp_ros: foreign ${TOTP_FOREIGN_PYTHON_PREFIX}/include/python3.11 -> ${TOTP_PYTHON_INCLUDE_DIR}")
message(STATUS "totp_ros: foreign ${TOTP_FOREIGN_PYTHON_PREFIX}/.../numpy/_core/include -> ${TOTP_NUMPY_INCLUDE_DIR}")

function(totp_map_foreign_python_includes)
  get_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(_count 0)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs OR NOT _dirs MATCHES "${TOTP_FOREIGN_PYTHON_PREFIX}")
      continue()
    endif()
    set(_mapped "")
    foreach(_dir IN LISTS _dirs)
      if(_dir STREQUAL "${TOTP_FOREIGN_PYTHON_PREFIX}/include/python3.11")
        set(_dir "${TOTP_PYTHON_INCLUDE_DIR}")
      elseif(_dir MATCHES "^${TOTP_FOREIGN_PYTHON_PREFIX}/lib/python3\\.11/site-packages/numpy/(_core/)?include$")
        set(_dir "${TOTP_NUMPY_INCLUDE_DIR}")
      elseif(_dir MATCHES "^${TOTP_FOREIGN_PYTHON_PREFIX}")
        message(FATAL_ERROR "venv_foreign_python_include.cmake: ${_target} names ${_dir}, which this file does not know how to map")
      endif()
      list(APPEND _mapped "${_dir}")
    endforeach()
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_mapped}")
    math(EXPR _count "${_count} + 1")
  endforeach()
  message(STATUS "totp_ros: mapped the foreign Python include dirs of ${_count} imported targets onto the venv's")
endfunction()

# Deferred to the end of the top-level CMakeLists.txt, when every find_package() has imported
# its targets, and before the generate step checks the paths.
cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL totp_map_foreign_python_includes)
