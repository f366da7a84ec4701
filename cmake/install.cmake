# What `cmake --install build --prefix P` puts in place besides the libraries,
# headers and programs that their own folders install (docs/install.md):
#   P/share/rcm/models/    the shipped weights, the model card, the licences of
#                          the weights they derive from (found relative to
#                          librcm_cv: matching/matcher.cc, so P may be moved whole)
#   P/lib/cmake/rcm/       rcmConfig.cmake, its version file, rcmTargets.cmake
#   P/lib/pkgconfig/rcm.pc
# and CPack's Debian package (`cpack -G DEB` in the build folder). Included by
# the top-level CMakeLists after every target exists.
include(CMakePackageConfigHelpers)

set(RCM_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/rcm)

# The shipped models and their notices. A weights file missing from the
# checkout (a clone without models/) is left out rather than failing the install.
set(RCM_MODEL_FILES "")
foreach(f rcm.safetensors rcm_lite.safetensors MODEL_CARD.md HISTORY.md LICENSE.magicpoint
          LICENSE.alike LICENSE.lund)
  if(EXISTS ${PROJECT_SOURCE_DIR}/models/${f})
    list(APPEND RCM_MODEL_FILES ${PROJECT_SOURCE_DIR}/models/${f})
  endif()
endforeach()
install(FILES ${RCM_MODEL_FILES} DESTINATION ${CMAKE_INSTALL_DATADIR}/rcm/models
        COMPONENT runtime)
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/CHANGELOG.md
        DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT runtime)

# The CMake package: find_package(rcm REQUIRED) then target_link_libraries(app rcm::rcm).
install(EXPORT rcmTargets NAMESPACE rcm:: DESTINATION ${RCM_CMAKE_INSTALL_DIR}
        COMPONENT runtime)
set(RCM_CONFIG_WITH_OPENCV ${RCM_WITH_OPENCV})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/rcmConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/rcmConfig.cmake
                              INSTALL_DESTINATION ${RCM_CMAKE_INSTALL_DIR}
                              PATH_VARS CMAKE_INSTALL_DATADIR)
# Before 1.0 a minor release may change the API: a consumer asking for 0.2 gets 0.2.x.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/rcmConfigVersion.cmake
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/rcmConfig.cmake ${PROJECT_BINARY_DIR}/rcmConfigVersion.cmake
        DESTINATION ${RCM_CMAKE_INSTALL_DIR} COMPONENT runtime)

# pkg-config: the matching layer (rcm::rcm) for builds without CMake. Paths are
# relative to the .pc file (${pcfiledir}), so a moved prefix still resolves.
file(RELATIVE_PATH RCM_PC_PREFIX_FROM_PCDIR ${CMAKE_INSTALL_FULL_LIBDIR}/pkgconfig
     ${CMAKE_INSTALL_PREFIX})
configure_file(${PROJECT_SOURCE_DIR}/cmake/rcm.pc.in ${PROJECT_BINARY_DIR}/rcm.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/rcm.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig
        COMPONENT runtime)

# The Debian package: rcm_<version>_amd64.deb, installed under /usr. Its library
# dependencies are Debian package names that dpkg-shlibdeps reads off the
# installed ELF files; what they do not show is named here.
set(CPACK_PACKAGE_NAME rcm)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_VENDOR "the rcm developers")
set(CPACK_PACKAGE_CONTACT "rcm developers <rcm@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)  # rcm_0.2.0_amd64.deb
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# The package's own libraries, for dpkg-shlibdeps to resolve between them.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS_PRIVATE_DIRS ${CMAKE_BINARY_DIR}/lib)
# OpenBLAS with OpenMP: LibTorch's BLAS here (the reference BLAS is ~30x slower);
# python3-numpy: rcm.Matches' arrays; colmap: rcm sfm's mapper (run as a program).
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libopenblas0-openmp, python3 (>= 3.11), python3 (<< 3.12), python3-numpy")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "colmap")
# What find_package(rcm) needs to build against the package.
set(CPACK_DEBIAN_PACKAGE_SUGGESTS
    "libtorch-dev, libopencv-dev, nlohmann-json3-dev, libsqlite3-dev, cmake, g++")
# The Python module goes where Debian's python3 looks under /usr
# (python/CMakeLists.txt installs it per prefix).
# One package of the listed components (a monolithic package would take every
# component but python_debian, the one it needs).
set(CPACK_COMPONENTS_ALL runtime)
if(RCM_PYTHON_COMPONENTS)
  list(APPEND CPACK_COMPONENTS_ALL python_debian)
endif()
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_GROUPING ALL_COMPONENTS_IN_ONE)
include(CPack)
