#!/usr/bin/env bash
# mpiexec for this project's machines and CI: Open MPI refuses to run as root unless told, and refuses more ranks
# than cores unless told; both are allowed here. Usage: bash scripts/mpirun.sh -n 2 build/rheodem run SCENE
if [ "$(id -u)" -eq 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
export OMPI_MCA_rmaps_base_oversubscribe=1
exec mpiexec "$@"
