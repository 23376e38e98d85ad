# The conduction solver, built against an installed tomomesh:
#   cmake -S examples/cpp -B build-conduction [-DCMAKE_PREFIX_PATH=PREFIX] [-DTOMOMESH_STATIC=ON]
#   cmake --build build-conduction
cmake_minimum_required(VERSION 3.16)
project(tomomesh_conduction LANGUAGES CXX)

find_package(tomomesh 0.1 REQUIRED)
option(TOMOMESH_STATIC "link the static library" OFF)

add_executable(conduction conduction.cpp)
target_compile_features(conduction PRIVATE cxx_std_17)
target_compile_options(conduction PRIVATE -Wall -Wextra -Werror)
if(TOMOMESH_STATIC)
  target_link_libraries(conduction PRIVATE tomomesh::tomomesh_static)
else()
  target_link_libraries(conduction PRIVATE tomomesh::tomomesh)
endif()
