# The Python package `motionspace`: a torch/extension.h + pybind11 module over the library, for
# Debian's /usr/bin/python3 with python3-torch (the same LibTorch as libtorch-dev, so tensors cross
# without copies). Built when python3-torch and pybind11-dev are present; `import motionspace` with
# PYTHONPATH=build/release/python; `cmake --install` puts it into PREFIX/lib/python3.X/dist-packages
# (where Debian's interpreter looks, for the default PREFIX=/usr/local).
set(MOTIONSPACE_PYTHON "/usr/bin/python3" CACHE FILEPATH "the interpreter whose torch the module is built for")
execute_process(COMMAND ${MOTIONSPACE_PYTHON} -c "import torch, sys; print(sys.version_info[0], sys.version_info[1], torch.__version__)"
  OUTPUT_VARIABLE MOTIONSPACE_PYTHON_TORCH RESULT_VARIABLE MOTIONSPACE_PYTHON_TORCH_RC ERROR_QUIET OUTPUT_STRIP_TRAILING_WHITESPACE)
# pybind11 finds this interpreter through CMake's FindPython (not the first python3 on PATH).
set(Python_EXECUTABLE ${MOTIONSPACE_PYTHON})
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
if(NOT MOTIONSPACE_PYTHON_TORCH_RC EQUAL 0 OR NOT pybind11_FOUND)
  message(WARNING "Python module not built: needs ${MOTIONSPACE_PYTHON} with torch (python3-torch) and pybind11-dev")
  return()
endif()
message(STATUS "Python module for ${MOTIONSPACE_PYTHON} (python, torch: ${MOTIONSPACE_PYTHON_TORCH})")
find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
find_library(MOTIONSPACE_TORCH_PYTHON_LIBRARY torch_python HINTS ${TORCH_INSTALL_PREFIX}/lib REQUIRED)

# No link-time optimisation: the module is a thin layer over the library (which is not built
# with it), and pybind11's default -flto made a 30 s serial link that warns.
set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
pybind11_add_module(motionspace_python MODULE src/module.cpp src/body_bindings.cpp src/data_bindings.cpp src/space_bindings.cpp src/sequence_bindings.cpp
  src/analysis_bindings.cpp)
set_target_properties(motionspace_python PROPERTIES OUTPUT_NAME _motionspace
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/motionspace)
target_link_libraries(motionspace_python PRIVATE motionspace::core ${MOTIONSPACE_TORCH_PYTHON_LIBRARY})
target_compile_definitions(motionspace_python PRIVATE TORCH_EXTENSION_NAME=_motionspace)
target_compile_options(motionspace_python PRIVATE ${MOTIONSPACE_WARNING_FLAGS})

# The pure-Python part next to the module, so the build tree is an importable package.
set(MOTIONSPACE_PYTHON_FILES __init__.py __init__.pyi __main__.py py.typed analysis.py)
foreach(f ${MOTIONSPACE_PYTHON_FILES})
  configure_file(motionspace/${f} ${CMAKE_CURRENT_BINARY_DIR}/motionspace/${f} COPYONLY)
endforeach()
# The launcher of `python -m motionspace` and the pip script, beside the package (motionspace_cli.py says why).
configure_file(motionspace_cli.py ${CMAKE_CURRENT_BINARY_DIR}/motionspace_cli.py COPYONLY)

execute_process(COMMAND ${MOTIONSPACE_PYTHON} -c "import sys; print(f'{sys.version_info[0]}.{sys.version_info[1]}')"
  OUTPUT_VARIABLE MOTIONSPACE_PYTHON_VERSION OUTPUT_STRIP_TRAILING_WHITESPACE)
# Debian's interpreter reads PREFIX/lib/python3.X/dist-packages for the default prefix /usr/local.
set(MOTIONSPACE_PYTHON_INSTALL_DIR lib/python${MOTIONSPACE_PYTHON_VERSION}/dist-packages CACHE PATH "site-packages, relative to the install prefix")
install(TARGETS motionspace_python LIBRARY DESTINATION ${MOTIONSPACE_PYTHON_INSTALL_DIR}/motionspace)
foreach(f ${MOTIONSPACE_PYTHON_FILES})
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/motionspace/${f} DESTINATION ${MOTIONSPACE_PYTHON_INSTALL_DIR}/motionspace)
endforeach()
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/motionspace_cli.py DESTINATION ${MOTIONSPACE_PYTHON_INSTALL_DIR})

if(MOTIONSPACE_BUILD_TESTS)
  execute_process(COMMAND ${MOTIONSPACE_PYTHON} -c "import pytest" RESULT_VARIABLE MOTIONSPACE_HAVE_PYTEST ERROR_QUIET)
  if(MOTIONSPACE_HAVE_PYTEST EQUAL 0)
    add_test(NAME python.pytest COMMAND ${MOTIONSPACE_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(python.pytest PROPERTIES TIMEOUT 900
      ENVIRONMENT "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};MOTIONSPACE_CLI=$<TARGET_FILE:motionspace>;MOTIONSPACE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  else()
    message(WARNING "python3-pytest not found: the Python tests are not run")
  endif()
endif()
