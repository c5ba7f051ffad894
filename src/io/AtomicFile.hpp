// A file that appears complete or not at all: written to "<path>.tmp", renamed onto <path> by commit().
// If commit() is never reached (an exception), the temporary file is removed and <path> is untouched.
#pragma once

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

namespace rheodem::io {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path) : path_(std::move(path)), tmp_(path_ + ".tmp"), out_(tmp_) {
    if (!out_) throw std::runtime_error("cannot write '" + tmp_ + "'" + system_reason());
    out_.precision(17);
  }
  ~AtomicFile() {
    if (!committed_) {
      out_.close();
      std::error_code ec;
      std::filesystem::remove(tmp_, ec);
    }
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::ostream& stream() { return out_; }

  void commit() {
    out_.flush();
    if (!out_) throw std::runtime_error("error while writing '" + tmp_ + "'" + system_reason());
    out_.close();
    std::filesystem::rename(tmp_, path_);
    committed_ = true;
  }

 private:
  /// The reason the last failed system call gave (a stream keeps no error of its own), as ": reason".
  static std::string system_reason() { return errno != 0 ? std::string(": ") + std::strerror(errno) : std::string(); }

  std::string path_, tmp_;
  std::ofstream out_;
  bool committed_ = false;
};

}  // namespace rheodem::io
