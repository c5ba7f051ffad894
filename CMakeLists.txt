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
find_package(nlohmann_json 3 REQUIRED CONFIG)  # Debian nlohmann-json3-dev: reading summaries and manifests
set(HDF5_PREFER_PARALLEL ON)
find_package(HDF5 REQUIRED COMPONENTS C)
if(NOT HDF5_IS_PARALLEL)
  message(FATAL_ERROR "rheodem needs the parallel (MPI) build of HDF5: apt-get install libhdf5-openmpi-dev")
endif()

add_library(rheodem_warnings INTERFACE)
target_compile_options(rheodem_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow $<$<BOOL:${RHEODEM_WERROR}>:-Werror>)
if(RHEODEM_NATIVE)
  target_compile_options(rheodem_warnings INTERFACE -march=native)
endif()

# Layers point one way: core <- comm <- io, analysis <- app. core never sees MPI.
add_library(rheodem_core STATIC
  src/core/Box.cpp
  src/core/Packing.cpp
  src/core/NeighborList.cpp
  src/core/PairForces.cpp
  src/core/Simulation.cpp
  src/core/TimeStep.cpp)
target_include_directories(rheodem_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(rheodem_core PRIVATE rheodem_warnings)
add_library(rheodem::core ALIAS rheodem_core)

# METIS: Debian's libmetis-dev ships no CMake config or .pc file, only the header and the library.
find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)
add_library(METIS::METIS UNKNOWN IMPORTED)
set_target_properties(METIS::METIS PROPERTIES IMPORTED_LOCATION "${METIS_LIBRARY}"
                                              INTERFACE_INCLUDE_DIRECTORIES "${METIS_INCLUDE_DIR}")

add_library(rheodem_comm STATIC
  src/comm/MpiContext.cpp
  src/comm/HaloExchange.cpp
  src/comm/partition_metis.cpp)
target_link_libraries(rheodem_comm PUBLIC rheodem::core MPI::MPI_CXX PRIVATE rheodem_warnings METIS::METIS)
add_library(rheodem::comm ALIAS rheodem_comm)

add_library(rheodem_analysis STATIC
  src/analysis/SteadyDetection.cpp
  src/analysis/BlockAverage.cpp
  src/analysis/Rheology.cpp
  src/analysis/Microstructure.cpp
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
  src/io/Checkpoint.cpp
  src/io/Xdmf.cpp
  src/io/JsonReader.cpp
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
  src/app/CollectCommand.cpp)
target_include_directories(rheodem PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(rheodem PRIVATE rheodem::io rheodem::comm rheodem::analysis CLI11::CLI11 nlohmann_json::nlohmann_json
                                      rheodem_warnings)
# The analyze command runs scripts/plot_analysis.py from the source tree.
target_compile_definitions(rheodem PRIVATE RHEODEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(RHEODEM_ENABLE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

feature_summary(WHAT ENABLED_FEATURES DISABLED_FEATURES)
