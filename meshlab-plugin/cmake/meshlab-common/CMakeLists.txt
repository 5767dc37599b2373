# libmeshlab-common 2025.07 with float scalar, built from the same Debian
# source tree as the headers, for linking the `gui` variant of the plugin
# (MeshLab 2025.07 desktop app, float) with --no-undefined: no float build of
# it is packaged. Only MeshLab's src/common, with its own CMakeLists.txt;
# vcglib, GLEW and easyexif come from the tree / the system as MeshLab's
# build would set them up. Driven by meshlab-plugin/build.sh gui.
cmake_minimum_required(VERSION 3.16)
project(meshlab_common_float LANGUAGES C CXX)
set(MESHLAB_SRC "" CACHE PATH "MeshLab 2025.07 source tree")
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_AUTOMOC ON)
set(CMAKE_AUTORCC ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(MESHLAB_BUILD_WITH_DOUBLE_SCALAR OFF)
set(MESHLAB_LIB_OUTPUT_DIR ${CMAKE_BINARY_DIR})
set(MESHLAB_LIB_INSTALL_DIR lib)
find_package(Qt5 5.15 REQUIRED COMPONENTS Core OpenGL Widgets Xml Network)
find_package(OpenGL REQUIRED)
find_package(GLEW REQUIRED)
find_package(Eigen3 REQUIRED)

add_library(vcglib INTERFACE)
target_include_directories(vcglib INTERFACE "${MESHLAB_SRC}/src/vcglib" ${EIGEN3_INCLUDE_DIR})
add_library(external-glew INTERFACE)
target_link_libraries(external-glew INTERFACE GLEW::GLEW OpenGL::GL)
add_library(external-easyexif STATIC "${MESHLAB_SRC}/src/external/easyexif-1.0/exif.cpp")
target_include_directories(external-easyexif PUBLIC "${MESHLAB_SRC}/src/external/easyexif-1.0")

add_subdirectory("${MESHLAB_SRC}/src/common" common)
