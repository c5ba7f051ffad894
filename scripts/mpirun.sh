#!/usr/bin/env bash
# mpiexec for this project's machines and CI: Open MPI refuses to run as root unless told, and refuses more ranks
# than cores unless told; both are allowed here. Usage: bash scripts/mpirun.sh -n 2 build/rheodem run SCENE
if [ "$(id -u)" -eq 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
export OMPI_MCA_rmaps_base_oversubscribe=1
# Single-copy (CMA) transfers are slow on the development VMs: with them the halo exchange of a 2 x 2000-sphere
# run took 0.082 ms per step, with plain shared-memory copies 0.053 (bench/README.md). Keep a value already set.
export OMPI_MCA_btl_vader_single_copy_mechanism=${OMPI_MCA_btl_vader_single_copy_mechanism:-none}
exec mpiexec "$@"
