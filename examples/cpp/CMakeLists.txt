# A program that uses an installed rcm (docs/install.md):
#   cmake -S examples/cpp -B build-example -DCMAKE_PREFIX_PATH=P
#   cmake --build build-example && build-example/match_two_images A.png B.png
cmake_minimum_required(VERSION 3.20)
project(rcm_example LANGUAGES CXX)

find_package(rcm 0.2 REQUIRED)

add_executable(match_two_images match_two_images.cc)
target_link_libraries(match_two_images PRIVATE rcm::rcm)
