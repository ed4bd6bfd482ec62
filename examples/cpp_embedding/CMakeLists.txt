# A program that embeds motionspace through its installed CMake package:
#   cmake -S examples/cpp_embedding -B build/embed -DCMAKE_PREFIX_PATH=<install prefix>
cmake_minimum_required(VERSION 3.22)
project(motionspace_embedding LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(motionspace 0.1 REQUIRED)
add_executable(embed_motionspace main.cpp)
# motionspace::process is the opt-in allocator and signal settings (motionspace/process.h).
target_link_libraries(embed_motionspace PRIVATE motionspace::motionspace motionspace::process)
