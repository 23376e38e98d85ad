# Builds the tomomesh C/C++ library with cargo and installs it the way C and C++
# projects find libraries: headers, shared and static library, pkg-config file and
# CMake package.
#
#   cmake -S cpp/capi -B build && cmake --build build && sudo cmake --install build
#
# Then: pkg-config --cflags --libs tomomesh, or find_package(tomomesh) and link
# tomomesh::tomomesh (shared) or tomomesh::tomomesh_static.
cmake_minimum_required(VERSION 3.16)

file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/../../Cargo.toml" cargo_version REGEX "^version = \"[0-9]+\\.[0-9]+\\.[0-9]+\"" LIMIT_COUNT 1)
string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+" cargo_version "${cargo_version}")
project(tomomesh VERSION ${cargo_version} DESCRIPTION "Tomography scan to conformal multi-region tetrahedral finite-element mesh" LANGUAGES C)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(TOMOMESH_PREBUILT_DIR "" CACHE PATH
    "A folder holding libtomomesh.so and libtomomesh.a built by cargo already (e.g. target/release); empty: build them here")

if(TOMOMESH_PREBUILT_DIR)
  set(library_dir "${TOMOMESH_PREBUILT_DIR}")
else()
  find_program(CARGO cargo REQUIRED)
  set(cargo_target "${CMAKE_CURRENT_BINARY_DIR}/cargo")
  set(library_dir "${cargo_target}/release")
  add_custom_target(tomomesh_cargo ALL
    COMMAND "${CARGO}" build --release --lib --manifest-path "${CMAKE_CURRENT_SOURCE_DIR}/../../Cargo.toml" --target-dir "${cargo_target}"
    COMMENT "Building libtomomesh with cargo (the first build takes a few minutes)"
    USES_TERMINAL VERBATIM)
endif()

# 0.x: a minor version is a new ABI (the soname build.rs gives the library).
if(PROJECT_VERSION_MAJOR EQUAL 0)
  set(abi "0.${PROJECT_VERSION_MINOR}")
else()
  set(abi "${PROJECT_VERSION_MAJOR}")
endif()
set(TOMOMESH_SONAME "libtomomesh.so.${abi}")
set(real_name "libtomomesh.so.${PROJECT_VERSION}")
set(libdir "${CMAKE_INSTALL_FULL_LIBDIR}")

install(FILES "${library_dir}/libtomomesh.so" DESTINATION "${CMAKE_INSTALL_LIBDIR}" RENAME "${real_name}"
        PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
install(CODE "
  file(CREATE_LINK \"${real_name}\" \"\$ENV{DESTDIR}${libdir}/${TOMOMESH_SONAME}\" SYMBOLIC)
  file(CREATE_LINK \"${TOMOMESH_SONAME}\" \"\$ENV{DESTDIR}${libdir}/libtomomesh.so\" SYMBOLIC)
")
install(FILES "${library_dir}/libtomomesh.a" DESTINATION "${CMAKE_INSTALL_LIBDIR}")
install(FILES include/tomomesh.h include/tomomesh.hpp DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}/tomomesh")

# What the static library needs besides itself (rustc --print native-static-libs).
set(TOMOMESH_STATIC_DEPENDENCIES "tet;gmp;mpfr;hdf5_serial;stdc++;lzma;gcc_s;util;rt;pthread;m;dl;c")
list(TRANSFORM TOMOMESH_STATIC_DEPENDENCIES PREPEND "-l" OUTPUT_VARIABLE static_flags)
string(JOIN " " TOMOMESH_LIBS_PRIVATE ${static_flags})
configure_file(cmake/tomomesh.pc.in tomomesh.pc @ONLY)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/tomomesh.pc" DESTINATION "${CMAKE_INSTALL_LIBDIR}/pkgconfig")

configure_package_config_file(cmake/tomomeshConfig.cmake.in tomomeshConfig.cmake
  INSTALL_DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/tomomesh"
  PATH_VARS CMAKE_INSTALL_INCLUDEDIR CMAKE_INSTALL_LIBDIR)
write_basic_package_version_file(tomomeshConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/tomomeshConfig.cmake" "${CMAKE_CURRENT_BINARY_DIR}/tomomeshConfigVersion.cmake"
        DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/tomomesh")
