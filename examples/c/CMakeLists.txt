# The C example built through the installed CMake package:
#   crates/capi/install.sh /tmp/sinew-prefix
#   cmake -S examples/c -B /tmp/sinew-c -DCMAKE_PREFIX_PATH=/tmp/sinew-prefix && cmake --build /tmp/sinew-c
cmake_minimum_required(VERSION 3.13)
project(sinew_receding_circle C)
find_package(sinew 0.1 REQUIRED)
add_executable(receding_circle receding_circle.c)
target_link_libraries(receding_circle PRIVATE sinew::sinew m)
set_target_properties(receding_circle PROPERTIES C_STANDARD 99 BUILD_RPATH "${sinew_DIR}/../..")
