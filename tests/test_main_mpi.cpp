// Catch2 main for tests that use the communication layer: MPI is initialised around the whole run, and the result
// is reduced over all ranks so that a failure on any rank fails every rank.
#define CATCH_CONFIG_RUNNER
#include <mpi.h>

#include <catch2/catch.hpp>

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  const int local = Catch::Session().run(argc, argv);
  int failed = local != 0 ? 1 : 0, any = 0;
  MPI_Allreduce(&failed, &any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return any ? (local != 0 ? local : 1) : 0;
}
