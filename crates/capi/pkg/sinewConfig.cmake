# CMake package config of the sinew C API: find_package(sinew REQUIRED),
# then target_link_libraries(app PRIVATE sinew::sinew) (shared library) or
# sinew::sinew_static. Installed by crates/capi/install.sh as
# PREFIX/lib/cmake/sinew/sinewConfig.cmake.
get_filename_component(_sinew_prefix "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)

if(NOT TARGET sinew::sinew)
  add_library(sinew::sinew SHARED IMPORTED)
  set_target_properties(sinew::sinew PROPERTIES
    IMPORTED_LOCATION "${_sinew_prefix}/lib/libsinew_c.so"
    INTERFACE_INCLUDE_DIRECTORIES "${_sinew_prefix}/include")
endif()
if(NOT TARGET sinew::sinew_static AND EXISTS "${_sinew_prefix}/lib/libsinew_c.a")
  add_library(sinew::sinew_static STATIC IMPORTED)
  set_target_properties(sinew::sinew_static PROPERTIES
    IMPORTED_LOCATION "${_sinew_prefix}/lib/libsinew_c.a"
    INTERFACE_INCLUDE_DIRECTORIES "${_sinew_prefix}/include"
    INTERFACE_LINK_LIBRARIES "pthread;dl;m")
endif()
set(sinew_FOUND TRUE)
unset(_sinew_prefix)
