find_package(Catch2 2 REQUIRED)
include(Catch)

# Fast unit tests: one Catch2 binary, one ctest test per TEST_CASE.
add_executable(rheodem_unit_tests
  test_main_mpi.cpp
  test_box.cpp
  test_packing.cpp
  test_pair_laws.cpp
  test_energy.cpp
  test_implicit.cpp
  test_neighbor_list.cpp
  test_engine.cpp
  test_scene.cpp
  test_lammps_data.cpp
  test_preflight.cpp
  test_block_average.cpp
  test_microstructure.cpp
  test_steady_detection.cpp
  test_model.cpp
  test_sweep.cpp
  test_ensemble.cpp)
target_link_libraries(rheodem_unit_tests PRIVATE rheodem::io rheodem::comm rheodem::analysis Catch2::Catch2 Eigen3::Eigen rheodem_warnings)
target_compile_definitions(rheodem_unit_tests PRIVATE RHEODEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
catch_discover_tests(rheodem_unit_tests TEST_PREFIX "unit: " PROPERTIES LABELS unit)

# Physics tests: small sheared suspensions run through the real executable; each takes tens of seconds.
set(RHEODEM_TEST_ENV OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1)
add_executable(rheodem_physics_tests test_main.cpp test_physics.cpp test_cli.cpp test_lammps_run.cpp)
target_link_libraries(rheodem_physics_tests PRIVATE rheodem::io rheodem::analysis Catch2::Catch2 rheodem_warnings)
target_compile_definitions(rheodem_physics_tests PRIVATE RHEODEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RHEODEM_EXECUTABLE="$<TARGET_FILE:rheodem>" RHEODEM_TEST_WORKDIR="${CMAKE_CURRENT_BINARY_DIR}/work"
  RHEODEM_MPIEXEC="${MPIEXEC_EXECUTABLE}")
add_dependencies(rheodem_physics_tests rheodem)
catch_discover_tests(rheodem_physics_tests TEST_PREFIX "physics: " PROPERTIES LABELS physics ENVIRONMENT "${RHEODEM_TEST_ENV}")

# Fuzz tests of the input readers (scene, particle CSV, LAMMPS data): thousands of mutated files in process, and a
# few dozen through the executable. Seeded (RHEODEM_FUZZ_SEED, RHEODEM_FUZZ_CASE): see test_fuzz_inputs.cpp.
add_executable(rheodem_fuzz_tests test_main.cpp test_fuzz_inputs.cpp)
target_link_libraries(rheodem_fuzz_tests PRIVATE rheodem::io Catch2::Catch2 rheodem_warnings)
target_compile_definitions(rheodem_fuzz_tests PRIVATE RHEODEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RHEODEM_EXECUTABLE="$<TARGET_FILE:rheodem>" RHEODEM_TEST_WORKDIR="${CMAKE_CURRENT_BINARY_DIR}/work"
  RHEODEM_MPIEXEC="${MPIEXEC_EXECUTABLE}")
add_dependencies(rheodem_fuzz_tests rheodem)
catch_discover_tests(rheodem_fuzz_tests TEST_PREFIX "fuzz: " PROPERTIES LABELS fuzz TIMEOUT 300
                     ENVIRONMENT "${RHEODEM_TEST_ENV}")

# MPI tests: the same binary under mpiexec at 1, 2, 3 and 4 ranks (oversubscribed on 2 cores); the test main
# reduces pass/fail over all ranks.
add_executable(rheodem_mpi_tests test_main_mpi.cpp test_mpi.cpp)
target_link_libraries(rheodem_mpi_tests PRIVATE rheodem::comm Catch2::Catch2 rheodem_warnings)
function(rheodem_add_mpi_test name target)
  cmake_parse_arguments(ARG "" "" "RANKS" ${ARGN})
  foreach(ranks IN LISTS ARG_RANKS)
    add_test(NAME "mpi: ${name} (${ranks} ranks)"
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${ranks} ${MPIEXEC_PREFLAGS}
                     $<TARGET_FILE:${target}> ${MPIEXEC_POSTFLAGS})
    set_tests_properties("mpi: ${name} (${ranks} ranks)" PROPERTIES PROCESSORS ${ranks} LABELS mpi
                         ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)
  endforeach()
endfunction()
rheodem_add_mpi_test("decomposition against one rank" rheodem_mpi_tests RANKS 1 2 3 4)

# run.h5 read back with h5py (the reader users have), from runs on 1, 2 and 3 ranks; the schema in docs/output.md.
add_test(NAME "h5: run.h5 on 1, 2 and 3 ranks, identical frames, schema of docs/output.md"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/h5/test_run_file.py $<TARGET_FILE:rheodem>
                 ${PROJECT_SOURCE_DIR}/docs/output.md ${CMAKE_CURRENT_BINARY_DIR}/work/h5-run-file)
set_tests_properties("h5: run.h5 on 1, 2 and 3 ranks, identical frames, schema of docs/output.md"
                     PROPERTIES LABELS "h5;mpi" PROCESSORS 3 ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)

# Checkpoint/restart with real runs: bit-identical continuation on 1, 2, 3 ranks (and 1 -> 3 in deterministic
# mode), SIGTERM, SIGKILL at random moments, damaged checkpoints.
add_test(NAME "h5: checkpoint and restart bit for bit, SIGTERM, SIGKILL, damaged checkpoints"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/h5/test_checkpoint.py $<TARGET_FILE:rheodem>
                 ${CMAKE_CURRENT_BINARY_DIR}/work/h5-checkpoint)
set_tests_properties("h5: checkpoint and restart bit for bit, SIGTERM, SIGKILL, damaged checkpoints"
                     PROPERTIES LABELS "h5;mpi" PROCESSORS 3 ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 900)

# run.xdmf and `rheodem export --lammps-dump` read back with xml.etree, h5py and (where installed) LAMMPS and ParaView.
add_test(NAME "h5: run.xdmf and the LAMMPS dump export against run.h5, error cases"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/h5/test_export.py $<TARGET_FILE:rheodem>
                 ${CMAKE_CURRENT_BINARY_DIR}/work/h5-export)
set_tests_properties("h5: run.xdmf and the LAMMPS dump export against run.h5, error cases"
                     PROPERTIES LABELS "h5;mpi" PROCESSORS 2 ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)

# scripts/plot_analysis.py (the figures of `rheodem analyze --out DIR`) on synthetic analysis CSVs: valid, non-blank
# PNGs, missing parts skipped, a wrong header an error naming the file with no figure or temporary file left.
add_test(NAME "analysis: plot_analysis.py draws the figures from the analysis CSVs"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/analysis/test_plot_analysis.py
                 ${PROJECT_SOURCE_DIR}/scripts/plot_analysis.py ${CMAKE_CURRENT_BINARY_DIR}/work/plot-analysis)
set_tests_properties("analysis: plot_analysis.py draws the figures from the analysis CSVs"
                     PROPERTIES LABELS analysis TIMEOUT 300)

# `rheodem analyze` on a real sheared run: identical results on 1, 2 and 3 ranks, fabric, frames and stress
# fractions checked against run.h5 with h5py, error cases (exit 2, nothing written, earlier results kept).
add_test(NAME "analysis: rheodem analyze on 1, 2 and 3 ranks, consistency with run.h5, error cases"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/analysis/test_analyze.py $<TARGET_FILE:rheodem>
                 ${CMAKE_CURRENT_BINARY_DIR}/work/analyze)
set_tests_properties("analysis: rheodem analyze on 1, 2 and 3 ranks, consistency with run.h5, error cases"
                     PROPERTIES LABELS "analysis;mpi" PROCESSORS 3 ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)

# Failures during a run: a write failure on rank 0 or rank 1 of 2 and 3 ranks, and a full disk (a small tmpfs), each
# end every rank with one message under a timeout; results of earlier runs and a run's own inputs are never destroyed.
add_test(NAME "h5: write failures on any rank and a full disk end every rank; results are never destroyed"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/h5/test_failures.py $<TARGET_FILE:rheodem>
                 ${CMAKE_CURRENT_BINARY_DIR}/work/h5-failures)
set_tests_properties("h5: write failures on any rank and a full disk end every rank; results are never destroyed"
                     PROPERTIES LABELS "h5;mpi" PROCESSORS 3 ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)

# run.until = "steady": the same stopping step on 1, 2 and 3 ranks (deterministic), after SIGKILL and --restart,
# an unreachable target reported, a tighter target runs longer, a too-short discard warned.
add_test(NAME "h5: runs that stop when steady and accurate, on 1-3 ranks and across a restart"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/h5/test_steady_stop.py $<TARGET_FILE:rheodem>
                 ${CMAKE_CURRENT_BINARY_DIR}/work/h5-steady-stop)
set_tests_properties("h5: runs that stop when steady and accurate, on 1-3 ranks and across a restart"
                     PROPERTIES LABELS "h5;mpi" PROCESSORS 3 ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)
# The energy balance (docs/model.md M15): a healthy run's residual is small and reported everywhere; the 4x-step
# viscous case of bench/bench_accuracy.py ends with exit 3.
add_test(NAME "h5: energy balance residual of a healthy run, the 4x-step viscous run stopped"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/h5/test_energy_balance.py $<TARGET_FILE:rheodem>
                 ${CMAKE_CURRENT_BINARY_DIR}/work/h5-energy-balance)
set_tests_properties("h5: energy balance residual of a healthy run, the 4x-step viscous run stopped"
                     PROPERTIES LABELS "h5;physics" ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 300)
# `rheodem model` (docs/model.md CM1-CM8): value lists and ranges, --table, --params (TOML, JSON) and flag
# overrides, the CSV columns of CM8, agreement with scripts/regime_model.py, bad input (exit 2, one message).
add_test(NAME "analysis: rheodem model lists, ranges, tables, parameter files and bad input"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/analysis/test_model_command.py $<TARGET_FILE:rheodem>
                 ${PROJECT_SOURCE_DIR}/docs/model.md ${CMAKE_CURRENT_BINARY_DIR}/work/model-command)
set_tests_properties("analysis: rheodem model lists, ranges, tables, parameter files and bad input"
                     PROPERTIES LABELS analysis TIMEOUT 300)

# scripts/fit_model.py on synthetic flow curves from `rheodem model` with known parameters and noise: parameters and
# phi_c recovered within 3 sigma, unsteady rows left out, regimes short of points "not fitted", malformed tables.
add_test(NAME "analysis: fit_model.py recovers known model parameters from synthetic flow curves"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/analysis/test_fit_model.py $<TARGET_FILE:rheodem>
                 ${PROJECT_SOURCE_DIR}/scripts/fit_model.py ${CMAKE_CURRENT_BINARY_DIR}/work/fit-model)
set_tests_properties("analysis: fit_model.py recovers known model parameters from synthetic flow curves"
                     PROPERTIES LABELS analysis TIMEOUT 600)

# scripts/plot_regimes.py (the paper's Figs. 2, 3, 5-8 with the model's lines) on a synthetic flow curve: valid,
# non-blank PNGs, analysis.json input, figures skipped for missing columns, malformed input (exit 2).
add_test(NAME "analysis: plot_regimes.py draws the paper's figures from a flow-curve table"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/analysis/test_plot_regimes.py $<TARGET_FILE:rheodem>
                 ${PROJECT_SOURCE_DIR}/scripts/plot_regimes.py ${PROJECT_SOURCE_DIR}/scripts/fit_model.py
                 ${CMAKE_CURRENT_BINARY_DIR}/work/plot-regimes)
set_tests_properties("analysis: plot_regimes.py draws the paper's figures from a flow-curve table"
                     PROPERTIES LABELS analysis TIMEOUT 600)

# scripts/study_results.py: tiny real campaigns stored, restored and regenerated; then the study's own store
# regenerated into a temporary directory must give the tables and fit committed under docs/validation/.
add_test(NAME "analysis: study_results.py stores, restores and regenerates the study's tables and figures"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/analysis/test_study_results.py $<TARGET_FILE:rheodem>
                 ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/work/study-results)
set_tests_properties("analysis: study_results.py stores, restores and regenerates the study's tables and figures"
                     PROPERTIES LABELS "analysis;campaign" ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)

# Campaigns: `rheodem sweep` (bad sweep files; a local campaign on 1 and 2 workers, SIGKILLed and resumed, equal to an
# uninterrupted one; a failing run; runs on 2 ranks; stop requests however early) and `rheodem collect` (the ensemble
# arithmetic by hand).
foreach(part IN ITEMS bad-sweeps ensemble local stops)
  add_test(NAME "campaign: ${part}"
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/campaign/test_campaign.py $<TARGET_FILE:rheodem>
                   ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/work/campaign-${part} ${part})
  set_tests_properties("campaign: ${part}" PROPERTIES LABELS campaign ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 600)
endforeach()
set_tests_properties("campaign: local" PROPERTIES PROCESSORS 2)

# A real Slurm (slurm-wlm and munge from scripts/setup.sh), private to the test: a 4-task array of tiny runs, two of
# them sent SIGTERM mid-run with scancel (--full and --batch), each checkpointed, requeued and finished; then collect.
# Skipped (exit 77) when not root.
add_test(NAME "slurm: a campaign as a job array, SIGTERM, checkpoint, requeue, collect"
         COMMAND /bin/bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/test_slurm_array.sh $<TARGET_FILE:rheodem>
                 ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/work/slurm)
set_tests_properties("slurm: a campaign as a job array, SIGTERM, checkpoint, requeue, collect"
                     PROPERTIES LABELS slurm PROCESSORS 2 SKIP_RETURN_CODE 77 TIMEOUT 300
                                ENVIRONMENT "${RHEODEM_TEST_ENV}")

# `cmake --install` into a temporary prefix, moved elsewhere, then the installed rheodem: --version, a 200-sphere run
# of an installed scene, and analyze with the figures from the installed plot_analysis.py.
add_test(NAME "install: cmake --install, then the installed rheodem --version, run and analyze with figures"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/install/test_install.py ${CMAKE_COMMAND}
                 ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/work/install ${PROJECT_VERSION}
                 ${RHEODEM_GIT_COMMIT})
set_tests_properties("install: cmake --install, then the installed rheodem --version, run and analyze with figures"
                     PROPERTIES LABELS install ENVIRONMENT "${RHEODEM_TEST_ENV}" TIMEOUT 300)
