# `cmake --install` installs the headers, the libraries and the CMake package `motionspace`:
#   find_package(motionspace REQUIRED)
#   target_link_libraries(app PRIVATE motionspace::motionspace)   # + motionspace::process in a program that opts in
include(CMakePackageConfigHelpers)
set(MOTIONSPACE_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/motionspace)

install(TARGETS motionspace_core motionspace_process EXPORT motionspaceTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS motionspace RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/motionspace DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/generated/motionspace/config.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/motionspace)
install(EXPORT motionspaceTargets NAMESPACE motionspace:: DESTINATION ${MOTIONSPACE_INSTALL_CMAKEDIR})

configure_package_config_file(cmake/motionspaceConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/motionspaceConfig.cmake
  INSTALL_DESTINATION ${MOTIONSPACE_INSTALL_CMAKEDIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/motionspaceConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/motionspaceConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/motionspaceConfigVersion.cmake
  DESTINATION ${MOTIONSPACE_INSTALL_CMAKEDIR})
