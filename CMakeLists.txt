cmake_minimum_required(VERSION 3.25)
project(roadfuse VERSION 0.1.0 LANGUAGES CXX)

# Release unless the user asks otherwise.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(ROADFUSE_NATIVE "Compile for this machine's CPU (-march=native)" ON)
option(ROADFUSE_BUILD_TESTS "Build the Catch2 test suite" ON)
option(ROADFUSE_BUILD_BENCH "Build the benchmarks in bench/" ON)
option(ROADFUSE_SANITIZE "Build everything with AddressSanitizer + UndefinedBehaviorSanitizer (scripts/test.sh --sanitize)" OFF)
option(ROADFUSE_FUZZ "Build the libFuzzer targets in tests/fuzz/ (clang only; scripts/fuzz.sh)" OFF)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
# MPI (Debian: libopenmpi-dev) spreads cv/ablate cells over ranks and runs data-parallel training
# (docs/SCALING.md); on when found. Without it the same code runs as one process.
find_package(MPI COMPONENTS CXX QUIET)
option(ROADFUSE_MPI "Build with MPI (cv/ablate over ranks, data-parallel train)" ${MPI_CXX_FOUND})
if(ROADFUSE_MPI AND NOT MPI_CXX_FOUND)
  message(FATAL_ERROR "ROADFUSE_MPI is ON but no MPI was found: install libopenmpi-dev (scripts/setup.sh) or configure with -DROADFUSE_MPI=OFF")
endif()

# ONNX (Debian: libonnx-dev + libprotobuf-dev) writes `roadfuse export --onnx` (fusion/onnx_export.h);
# on when found. Without it the binary builds and `roadfuse export` says it lacks ONNX support.
find_package(Protobuf QUIET)
if(Protobuf_FOUND)
  find_package(ONNX QUIET)
endif()
set(ROADFUSE_ONNX_FOUND OFF)
if(Protobuf_FOUND AND ONNX_FOUND AND TARGET onnx AND TARGET onnx_proto)
  set(ROADFUSE_ONNX_FOUND ON)
endif()
option(ROADFUSE_ONNX "Build with ONNX export (roadfuse export --onnx)" ${ROADFUSE_ONNX_FOUND})
if(ROADFUSE_ONNX AND NOT ROADFUSE_ONNX_FOUND)
  message(FATAL_ERROR "ROADFUSE_ONNX is ON but ONNX or Protobuf was not found: install libonnx-dev libprotobuf-dev (scripts/setup.sh) or configure with -DROADFUSE_ONNX=OFF")
endif()

# GCC 12 reports false maybe-uninitialized positives inside Eigen's AVX-512 kernels.
set(ROADFUSE_WARNINGS -Wall -Wextra -Wpedantic -Wshadow=local -Wno-unused-parameter -Wno-maybe-uninitialized)
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  # Clang has neither -Wshadow=local nor -Wmaybe-uninitialized.
  set(ROADFUSE_WARNINGS -Wall -Wextra -Wpedantic -Wno-unused-parameter)
endif()

# Sanitizers apply to every target (libraries, CLI, tests) so that a report points into our code.
# Instrumented builds use -O1 and line tables only (-g1): a third of the -O3 -g compile time
# (nn/conv_fast.cpp: 19 s against 64 s), and the reports still name file and line.
set(ROADFUSE_SANITIZER_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined -g1)
if(ROADFUSE_SANITIZE OR ROADFUSE_FUZZ)
  string(REPLACE "-O3" "-O1" CMAKE_CXX_FLAGS_RELEASE "${CMAKE_CXX_FLAGS_RELEASE}")
endif()
if(ROADFUSE_SANITIZE)
  add_compile_options(${ROADFUSE_SANITIZER_FLAGS})
  add_link_options(-fsanitize=address,undefined)
endif()
if(ROADFUSE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "ROADFUSE_FUZZ needs clang (libFuzzer): configure with CXX=clang++-14")
  endif()
  # The libraries get coverage instrumentation (fuzzer-no-link); only the fuzz targets link libFuzzer.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined -g1)
  add_link_options(-fsanitize=address,undefined)
endif()
set(ROADFUSE_ARCH_FLAGS "")
if(ROADFUSE_NATIVE)
  set(ROADFUSE_ARCH_FLAGS -march=native)
endif()

# One static library per concern. Sources are globbed, so a new file in a folder needs no edit here.
# A library's folder may have subfolders (train/core, train/runs, train/apply); train/cli is the binary.
function(roadfuse_library name dir)
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/${dir}/*.cpp)
  list(FILTER sources EXCLUDE REGEX ".*/train/cli/.*")
  if(NOT sources)
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE ${CMAKE_SOURCE_DIR})
    target_link_libraries(${name} INTERFACE ${ARGN})
    return()
  endif()
  add_library(${name} STATIC ${sources})
  target_include_directories(${name} PUBLIC ${CMAKE_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${ROADFUSE_WARNINGS})
  target_compile_options(${name} PUBLIC ${ROADFUSE_ARCH_FLAGS})
  target_link_libraries(${name} PUBLIC ${ARGN})
endfunction()

roadfuse_library(roadfuse_nn nn Eigen3::Eigen OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json)
# Version and git commit for the provenance records (nn/build_info.h): a header generated at every
# build by cmake/git_commit.cmake, rewritten only when the commit changes (a new HEAD or a tree
# that became dirty or clean), so that only nn/build_info.cpp recompiles then.
set(ROADFUSE_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated)
file(MAKE_DIRECTORY ${ROADFUSE_GENERATED_DIR})  # protoc writes there too, and needs it to exist
add_custom_target(roadfuse_git_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DVERSION=${PROJECT_VERSION}
          -DOUTPUT=${ROADFUSE_GENERATED_DIR}/roadfuse_git_commit.h -P ${CMAKE_SOURCE_DIR}/cmake/git_commit.cmake
  BYPRODUCTS ${ROADFUSE_GENERATED_DIR}/roadfuse_git_commit.h
  VERBATIM)
add_dependencies(roadfuse_nn roadfuse_git_commit)
target_include_directories(roadfuse_nn PRIVATE ${ROADFUSE_GENERATED_DIR})
roadfuse_library(roadfuse_data data roadfuse_nn opencv_core opencv_imgproc opencv_imgcodecs)
roadfuse_library(roadfuse_fusion fusion roadfuse_data)
roadfuse_library(roadfuse_eval eval roadfuse_data)
roadfuse_library(roadfuse_train train roadfuse_fusion roadfuse_data roadfuse_eval)
if(ROADFUSE_MPI)
  # Only train/runs/distributed.cpp includes <mpi.h>; everything else sees train/runs/distributed.h.
  target_link_libraries(roadfuse_train PUBLIC MPI::MPI_CXX)
  target_compile_definitions(roadfuse_train PRIVATE ROADFUSE_WITH_MPI)
endif()

# TensorBoard event files (eval/tensorboard.h): our subset of TensorBoard's event.proto and
# summary.proto (eval/proto/), compiled by protoc (Debian: protobuf-compiler) against libprotobuf;
# on when both are found. Without them the build goes on and training writes no event files (it
# says so once, where train.tensorboard asks for them).
set(ROADFUSE_TENSORBOARD_FOUND OFF)
if(Protobuf_FOUND AND Protobuf_PROTOC_EXECUTABLE AND TARGET protobuf::libprotobuf)
  set(ROADFUSE_TENSORBOARD_FOUND ON)
endif()
option(ROADFUSE_TENSORBOARD "Build the TensorBoard event writer (train.tensorboard)" ${ROADFUSE_TENSORBOARD_FOUND})
if(ROADFUSE_TENSORBOARD AND NOT ROADFUSE_TENSORBOARD_FOUND)
  message(FATAL_ERROR "ROADFUSE_TENSORBOARD is ON but protoc or libprotobuf was not found: install protobuf-compiler libprotobuf-dev (scripts/setup.sh) or configure with -DROADFUSE_TENSORBOARD=OFF")
endif()
if(ROADFUSE_TENSORBOARD)
  add_library(roadfuse_tensorboard_proto STATIC)
  protobuf_generate(TARGET roadfuse_tensorboard_proto LANGUAGE cpp
                    PROTOS ${CMAKE_SOURCE_DIR}/eval/proto/event.proto ${CMAKE_SOURCE_DIR}/eval/proto/summary.proto
                    IMPORT_DIRS ${CMAKE_SOURCE_DIR} PROTOC_OUT_DIR ${ROADFUSE_GENERATED_DIR})
  target_include_directories(roadfuse_tensorboard_proto PUBLIC ${ROADFUSE_GENERATED_DIR})
  target_link_libraries(roadfuse_tensorboard_proto PUBLIC protobuf::libprotobuf)
  # Only eval/tensorboard.cpp includes the generated headers; the rest sees eval/tensorboard.h.
  target_link_libraries(roadfuse_eval PUBLIC roadfuse_tensorboard_proto)
  target_compile_definitions(roadfuse_eval PRIVATE ROADFUSE_WITH_TENSORBOARD)
else()
  message(STATUS "roadfuse: no protoc/libprotobuf: training writes no TensorBoard event files")
endif()

if(ROADFUSE_ONNX)
  # Only fusion/onnx_export.cpp includes the ONNX headers; the rest sees fusion/onnx_export.h.
  target_link_libraries(roadfuse_fusion PUBLIC onnx_proto)
  target_compile_definitions(roadfuse_fusion PRIVATE ROADFUSE_WITH_ONNX)
endif()

# The CLI: train/cli/main.cpp and one train/cli/<name>.cpp per subcommand, each registering
# itself (see train/cli/cli.h).
file(GLOB cli_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/train/cli/*.cpp)
add_executable(roadfuse ${cli_sources})
target_compile_options(roadfuse PRIVATE ${ROADFUSE_WARNINGS})
target_link_libraries(roadfuse PRIVATE roadfuse_train CLI11::CLI11)

if(ROADFUSE_BUILD_TESTS)
  enable_testing()
  find_package(Catch2 2 REQUIRED)
  include(Catch)
  add_library(roadfuse_catch_main STATIC tests/catch_main.cpp)
  target_link_libraries(roadfuse_catch_main PUBLIC Catch2::Catch2)
  # One test binary per concern: tests/test_<area>_*.cpp.
  foreach(area nn data fusion eval train)
    file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/test_${area}_*.cpp)
    if(test_sources)
      add_executable(test_${area} ${test_sources})
      target_compile_options(test_${area} PRIVATE ${ROADFUSE_WARNINGS})
      target_link_libraries(test_${area} PRIVATE roadfuse_${area} roadfuse_catch_main)
      target_compile_definitions(test_${area} PRIVATE
        ROADFUSE_TEST_DATA="${CMAKE_SOURCE_DIR}/tests/data"
        ROADFUSE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
        ROADFUSE_BINARY="$<TARGET_FILE:roadfuse>")
      if(ROADFUSE_ONNX AND area STREQUAL "train")
        # tests/test_train_export.cpp parses the exported models back and runs ONNX's checker and
        # shape inference on them.
        target_link_libraries(test_${area} PRIVATE onnx)
        target_compile_definitions(test_${area} PRIVATE ROADFUSE_WITH_ONNX)
      endif()
      if(ROADFUSE_TENSORBOARD AND (area STREQUAL "eval" OR area STREQUAL "train"))
        # tests/tfevents.h reads the event files back with the generated classes.
        target_compile_definitions(test_${area} PRIVATE ROADFUSE_WITH_TENSORBOARD)
      endif()
      # Tests that run the binary find it built: scripts/test.sh builds everything before ctest.
      catch_discover_tests(test_${area} WORKING_DIRECTORY ${CMAKE_BINARY_DIR} PROPERTIES TIMEOUT 600)
    endif()
  endforeach()
  # What tests/cli/report_html.sh reads a screenshot with: its size and colour spread.
  add_executable(image_stats tests/tools/image_stats.cpp)
  target_compile_options(image_stats PRIVATE ${ROADFUSE_WARNINGS})
  target_link_libraries(image_stats PRIVATE opencv_core opencv_imgcodecs)
  # Whole-binary checks of the CLI live in tests/cli/*.sh. Exit code 77 is a skip (a script whose
  # tool, such as chromium, is absent says so and skips).
  file(GLOB cli_tests CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/cli/*.sh)
  foreach(script ${cli_tests})
    get_filename_component(stem ${script} NAME_WE)
    add_test(NAME cli.${stem} COMMAND bash ${script} $<TARGET_FILE:roadfuse> ${CMAKE_SOURCE_DIR})
    set_tests_properties(cli.${stem} PROPERTIES TIMEOUT 600 SKIP_RETURN_CODE 77
                         ENVIRONMENT "ROADFUSE_IMAGE_STATS=$<TARGET_FILE:image_stats>")
  endforeach()
  if(ROADFUSE_MPI)
    # Under `mpirun -np 2` (tests/mpi/): the communicator itself, then whole-CLI checks of
    # distributed cv and data-parallel train. Root may run OpenMPI here; 2 ranks may share cores.
    set(mpi_test_env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
                     OMPI_MCA_rmaps_base_oversubscribe=1 OMPI_MCA_hwloc_base_binding_policy=none)
    if(ROADFUSE_SANITIZE)
      # What OpenMPI allocates for the process's lifetime is not ours to report.
      list(APPEND mpi_test_env ASAN_OPTIONS=detect_leaks=0)
    endif()
    add_executable(test_mpi tests/mpi/test_distributed.cpp)
    target_compile_options(test_mpi PRIVATE ${ROADFUSE_WARNINGS})
    target_link_libraries(test_mpi PRIVATE roadfuse_train Catch2::Catch2)
    add_test(NAME mpi.communicator COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 $<TARGET_FILE:test_mpi>)
    set_tests_properties(mpi.communicator PROPERTIES TIMEOUT 120 ENVIRONMENT "${mpi_test_env}")
    file(GLOB mpi_cli_tests CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/mpi/*.sh)
    foreach(script ${mpi_cli_tests})
      get_filename_component(stem ${script} NAME_WE)
      add_test(NAME mpi.${stem} COMMAND bash ${script} $<TARGET_FILE:roadfuse> ${CMAKE_SOURCE_DIR} ${MPIEXEC_EXECUTABLE})
      set_tests_properties(mpi.${stem} PROPERTIES TIMEOUT 600 ENVIRONMENT "${mpi_test_env}")
    endforeach()
  endif()
endif()

if(ROADFUSE_BUILD_BENCH)
  file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/bench_*.cpp)
  foreach(src ${bench_sources})
    get_filename_component(stem ${src} NAME_WE)
    add_executable(${stem} ${src})
    target_compile_options(${stem} PRIVATE ${ROADFUSE_WARNINGS})
    target_link_libraries(${stem} PRIVATE roadfuse_train)
  endforeach()
endif()

if(ROADFUSE_FUZZ)
  # One libFuzzer binary per tests/fuzz/fuzz_<name>.cpp (scripts/fuzz.sh builds and runs them all).
  file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/fuzz/fuzz_*.cpp)
  foreach(src ${fuzz_sources})
    get_filename_component(stem ${src} NAME_WE)
    add_executable(${stem} ${src})
    target_compile_options(${stem} PRIVATE ${ROADFUSE_WARNINGS})
    # Each links only the layer it exercises, so the reader targets build without the upper layers.
    if(stem STREQUAL "fuzz_safetensors")
      target_link_libraries(${stem} PRIVATE roadfuse_nn)
    elseif(stem STREQUAL "fuzz_config")
      target_link_libraries(${stem} PRIVATE roadfuse_train)
    else()
      target_link_libraries(${stem} PRIVATE roadfuse_data)
    endif()
    target_link_options(${stem} PRIVATE -fsanitize=fuzzer)
  endforeach()
endif()
