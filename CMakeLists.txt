cmake_minimum_required(VERSION 3.25)
project(rheodem VERSION 0.1.0 LANGUAGES C CXX)  # C is needed: FindHDF5 try-compiles a .c file

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(RHEODEM_ENABLE_TESTS "Build the Catch2 test suite" ON)
option(RHEODEM_WERROR "Treat warnings as errors" OFF)
option(RHEODEM_NATIVE "Optimise for the build machine's CPU (-march=native)" OFF)

include(FeatureSummary)
add_feature_info(tests RHEODEM_ENABLE_TESTS "Catch2 unit, MPI and physics tests")
add_feature_info(native RHEODEM_NATIVE "-march=native")

set(MPI_CXX_SKIP_MPICXX ON)
find_package(MPI REQUIRED COMPONENTS CXX)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED CONFIG)
find_package(toml11 REQUIRED CONFIG)
find_package(nlohmann_json 3 REQUIRED CONFIG)  # Debian nlohmann-json3-dev: summaries, manifests, parameter files
set(HDF5_PREFER_PARALLEL ON)
find_package(HDF5 REQUIRED COMPONENTS C)
if(NOT HDF5_IS_PARALLEL)
  message(FATAL_ERROR "rheodem needs the parallel (MPI) build of HDF5: apt-get install libhdf5-openmpi-dev")
endif()

add_library(rheodem_warnings INTERFACE)
target_compile_options(rheodem_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow $<$<BOOL:${RHEODEM_WERROR}>:-Werror>)
# No contraction of a*b+c into fused multiply-adds, whatever the target: where FMA exists (-march=native here,
# aarch64 always) GCC contracts a loop's vectorised body and its scalar remainder differently, so a pair's forces
# would depend on where it falls in a batch and deterministic runs would differ between rank counts. (No effect on the
# default x86-64 target, which has no FMA.)
target_compile_options(rheodem_warnings INTERFACE -ffp-contract=off)
if(RHEODEM_NATIVE)
  target_compile_options(rheodem_warnings INTERFACE -march=native)
endif()

# Layers point one way: core <- comm <- io, analysis <- app. core never sees MPI.
add_library(rheodem_core STATIC
  src/core/Box.cpp
  src/core/ImplicitLubrication.cpp
  src/core/Packing.cpp
  src/core/NeighborList.cpp
  src/core/PairForces.cpp
  src/core/Simulation.cpp
  src/core/TimeStep.cpp)
target_include_directories(rheodem_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(rheodem_core PRIVATE rheodem_warnings)
add_library(rheodem::core ALIAS rheodem_core)
# Native builds take the tangential lubrication's logarithms from glibc's vector maths (libmvec, part of libc6-dev),
# 4 or 8 at a time (src/core/PairForces.cpp, log_in_place); the default build keeps the scalar std::log.
if(RHEODEM_NATIVE)
  find_library(RHEODEM_LIBMVEC mvec)
  if(RHEODEM_LIBMVEC)
    target_compile_definitions(rheodem_core PRIVATE RHEODEM_HAVE_LIBMVEC)
    target_link_libraries(rheodem_core PUBLIC ${RHEODEM_LIBMVEC})
  endif()
endif()
# The pair kernel's batched geometry loop (#pragma omp simd; no OpenMP runtime) vectorises its square roots only
# without errno: sqrt of a squared distance never sets it, and no result changes.
set_source_files_properties(src/core/PairForces.cpp PROPERTIES COMPILE_OPTIONS "-fopenmp-simd;-fno-math-errno")

# METIS: Debian's libmetis-dev ships no CMake config or .pc file, only the header and the library.
find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)
add_library(METIS::METIS UNKNOWN IMPORTED)
set_target_properties(METIS::METIS PROPERTIES IMPORTED_LOCATION "${METIS_LIBRARY}"
                                              INTERFACE_INCLUDE_DIRECTORIES "${METIS_INCLUDE_DIR}")

add_library(rheodem_comm STATIC
  src/comm/MpiContext.cpp
  src/comm/DomainDecomposition.cpp
  src/comm/HaloExchange.cpp
  src/comm/Migration.cpp
  src/comm/MpiReductions.cpp
  src/comm/PairResultExchange.cpp
  src/comm/partition_metis.cpp)
target_link_libraries(rheodem_comm PUBLIC rheodem::core MPI::MPI_CXX PRIVATE rheodem_warnings METIS::METIS)
add_library(rheodem::comm ALIAS rheodem_comm)

add_library(rheodem_analysis STATIC
  src/analysis/SteadyDetection.cpp
  src/analysis/BlockAverage.cpp
  src/analysis/Rheology.cpp
  src/analysis/Microstructure.cpp
  src/analysis/MicrostructureStatistics.cpp
  src/analysis/ConstitutiveModel.cpp
  src/analysis/Regime.cpp
  src/analysis/Ensemble.cpp)
target_link_libraries(rheodem_analysis PUBLIC rheodem::core PRIVATE rheodem_warnings Eigen3::Eigen)
add_library(rheodem::analysis ALIAS rheodem_analysis)

add_library(rheodem_io STATIC
  src/io/Scene.cpp
  src/io/InitialFile.cpp
  src/io/Preflight.cpp
  src/io/ParticleCsv.cpp
  src/io/LammpsData.cpp
  src/io/RunOutput.cpp
  src/io/Hdf5.cpp
  src/io/RunFile.cpp
  src/io/RunFileReader.cpp
  src/io/AnalysisOutput.cpp
  src/io/Checkpoint.cpp
  src/io/Xdmf.cpp
  src/io/ModelParamsFile.cpp
  src/io/Expression.cpp
  src/io/Sweep.cpp
  src/io/Manifest.cpp)
# hdf5.h includes mpi.h, which the HDF5 target does not carry: always together with MPI::MPI_CXX.
target_link_libraries(rheodem_io PUBLIC rheodem::core rheodem::comm rheodem::analysis MPI::MPI_CXX HDF5::HDF5
                                 PRIVATE rheodem_warnings toml11::toml11 nlohmann_json::nlohmann_json)
target_compile_definitions(rheodem_io PRIVATE RHEODEM_VERSION="${PROJECT_VERSION}")
add_library(rheodem::io ALIAS rheodem_io)

add_executable(rheodem src/app/main.cpp src/app/RunCommand.cpp src/app/OutputDirectory.cpp src/app/ExportCommand.cpp
  src/app/AnalyzeCommand.cpp src/app/ModelCommand.cpp src/app/Process.cpp src/app/CampaignTask.cpp
  src/app/CampaignStatus.cpp src/app/CampaignRunner.cpp src/app/SlurmScript.cpp src/app/SweepCommand.cpp
  src/app/CollectCommand.cpp src/app/BuildInfo.cpp src/app/SteadyStop.cpp)
target_include_directories(rheodem PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(rheodem PRIVATE rheodem::io rheodem::comm rheodem::analysis CLI11::CLI11 nlohmann_json::nlohmann_json
                                      rheodem_warnings)

# `rheodem --version` and the run-time scripts (src/app/BuildInfo.hpp): the version, the commit of the source tree
# at configure time (a new commit reconfigures: HEAD's reflog is a configure dependency), and the installed scripts
# directory relative to the installed executable (then the source tree's scripts/). They go into a generated header
# that only BuildInfo.cpp includes (rewritten only when a value changes): a commit recompiles that one file.
include(GNUInstallDirs)
set(RHEODEM_GIT_COMMIT "unknown")
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND "${GIT_EXECUTABLE}" rev-parse --show-toplevel --absolute-git-dir
                  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}" RESULT_VARIABLE git_result OUTPUT_VARIABLE git_dirs
                  ERROR_QUIET OUTPUT_STRIP_TRAILING_WHITESPACE)
  string(REPLACE "\n" ";" git_dirs "${git_dirs}")
  list(LENGTH git_dirs git_dir_count)
  if(git_result EQUAL 0 AND git_dir_count EQUAL 2)
    list(GET git_dirs 0 git_toplevel)
    list(GET git_dirs 1 git_dir)
    file(REAL_PATH "${git_toplevel}" git_toplevel)
    file(REAL_PATH "${PROJECT_SOURCE_DIR}" source_real)
    if(git_toplevel STREQUAL source_real)  # not a tarball unpacked inside some other repository
      execute_process(COMMAND "${GIT_EXECUTABLE}" describe --always --dirty WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}"
                      RESULT_VARIABLE git_result OUTPUT_VARIABLE git_describe ERROR_QUIET
                      OUTPUT_STRIP_TRAILING_WHITESPACE)
      if(git_result EQUAL 0 AND NOT git_describe STREQUAL "")
        set(RHEODEM_GIT_COMMIT "${git_describe}")
      endif()
      foreach(git_file HEAD logs/HEAD)
        if(EXISTS "${git_dir}/${git_file}")
          set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${git_dir}/${git_file}")
        endif()
      endforeach()
    endif()
  endif()
endif()
file(RELATIVE_PATH rheodem_scripts_from_bindir "/prefix/${CMAKE_INSTALL_BINDIR}"
     "/prefix/${CMAKE_INSTALL_DATADIR}/rheodem/scripts")
file(CONFIGURE OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/generated/app/BuildInfoValues.hpp" @ONLY CONTENT [[
// Generated by CMakeLists.txt at configure time; included by src/app/BuildInfo.cpp only.
#pragma once
#define RHEODEM_VERSION "@PROJECT_VERSION@"
#define RHEODEM_GIT_COMMIT "@RHEODEM_GIT_COMMIT@"
#define RHEODEM_SOURCE_DIR "@PROJECT_SOURCE_DIR@"
#define RHEODEM_SCRIPTS_FROM_BINDIR "@rheodem_scripts_from_bindir@"
]])
target_include_directories(rheodem PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
message(STATUS "rheodem ${PROJECT_VERSION}, git ${RHEODEM_GIT_COMMIT}")

# `cmake --install build --prefix DIR`: the executable, the scripts it runs (plot_analysis.py, found relative to the
# executable) with the model and figure scripts, the example scenes, and the documentation.
install(TARGETS rheodem RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(PROGRAMS scripts/plot_analysis.py scripts/regime_model.py scripts/fit_model.py scripts/plot_regimes.py
        DESTINATION ${CMAKE_INSTALL_DATADIR}/rheodem/scripts)
install(FILES scripts/script_io.py DESTINATION ${CMAKE_INSTALL_DATADIR}/rheodem/scripts)  # imported by the scripts
install(FILES scenes/default.toml scenes/physics-test.toml scenes/study.toml scenes/study-microstructure.toml
        DESTINATION ${CMAKE_INSTALL_DATADIR}/rheodem/scenes)
install(FILES README.md ARCHITECTURE.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES docs/model.md docs/analysis.md docs/output.md docs/accuracy.md DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs)
install(FILES docs/validation/plan.md DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs/validation)

if(RHEODEM_ENABLE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

feature_summary(WHAT ENABLED_FEATURES DISABLED_FEATURES)
