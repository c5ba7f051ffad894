// A whole text file in one string, and out again (atomically, io/AtomicFile.hpp).
#pragma once

#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>

#include "io/AtomicFile.hpp"

namespace rheodem::io {

/// The content of the file at `path`; nothing when it cannot be opened.
inline std::optional<std::string> read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

/// `text` as the content of the file at `path`, complete or not at all.
inline void write_text(const std::filesystem::path& path, const std::string& text) {
  AtomicFile file(path.string());
  file.stream() << text;
  file.commit();
}

}  // namespace rheodem::io
