// MPI start-up and shut-down, and the one way a run ends on error.
#pragma once

#include <mpi.h>

#include <string>
#include <string_view>

namespace rheodem::comm {

/// Initialises MPI for the lifetime of the object (MPI_Init_thread, FUNNELED) and finalises it after.
class MpiContext {
 public:
  MpiContext(int& argc, char**& argv);
  ~MpiContext();
  MpiContext(const MpiContext&) = delete;
  MpiContext& operator=(const MpiContext&) = delete;

  MPI_Comm comm() const { return MPI_COMM_WORLD; }
  int rank() const { return rank_; }
  int size() const { return size_; }

 private:
  int rank_ = 0;
  int size_ = 1;
};

/// Collective: `text` as rank `root` holds it, on every rank.
std::string broadcast(MPI_Comm comm, std::string text, int root = 0);

/// Collective: the message of the lowest rank whose `local_error` is not empty, on every rank ("" when no rank
/// failed). An error that some ranks see is then raised by all of them together, none left waiting in a
/// collective call.
std::string first_error(MPI_Comm comm, const std::string& local_error);

}  // namespace rheodem::comm
