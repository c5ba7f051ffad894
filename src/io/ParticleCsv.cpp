#include "io/ParticleCsv.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <unordered_set>

#include "io/AtomicFile.hpp"
#include "io/Scene.hpp"

namespace rheodem::io {

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) out.push_back(trim(field));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

/// The line as the header would be compared: fields trimmed and joined by commas.
std::string normalized(const std::string& line) {
  std::string joined;
  for (const auto& f : split(trim(line))) joined += (joined.empty() ? "" : ",") + f;
  return joined;
}

}  // namespace

bool is_particle_csv_header(const std::string& line) {
  return normalized(line) == kParticleCsvHeader;
}

bool is_particle_csv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    return normalized(t) == kParticleCsvHeader;
  }
  return false;
}

std::vector<core::ParticleState> read_particle_csv(const std::string& path, const core::Vec3& box_lengths) {
  std::ifstream in(path);
  if (!in) throw SceneError("particle file '" + path + "' cannot be opened");
  std::vector<core::ParticleState> particles;
  std::unordered_set<std::int64_t> ids;
  std::string line;
  std::size_t line_no = 0;
  bool header_seen = false;
  auto fail = [&](const std::string& why) { return SceneError(path + ":" + std::to_string(line_no) + ": " + why); };
  while (std::getline(in, line)) {
    ++line_no;
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    const auto fields = split(t);
    if (!header_seen) {
      if (normalized(t) != kParticleCsvHeader)
        throw fail(std::string("expected the header '") + kParticleCsvHeader + "', found '" + t + "'");
      header_seen = true;
      continue;
    }
    if (fields.size() != 11) throw fail("expected 11 comma-separated values, found " + std::to_string(fields.size()));
    double value[11];
    for (std::size_t k = 0; k < 11; ++k) {
      const std::string& f = fields[k];
      const char* first = f.data();
      const char* last = f.data() + f.size();
      auto [ptr, ec] = std::from_chars(first, last, value[k]);
      if (ec != std::errc() || ptr != last || !std::isfinite(value[k]))
        throw fail("column " + std::to_string(k + 1) + " ('" + f + "') is not a finite number");
    }
    core::ParticleState p;
    if (value[0] != std::floor(value[0]) || value[0] < 0 || value[0] >= 4294967296.0)
      throw fail("id must be an integer in [0, 2^32)");
    p.id = static_cast<std::int64_t>(value[0]);
    if (!ids.insert(p.id).second) throw fail("duplicate id " + std::to_string(p.id));
    p.diameter = value[1];
    if (!(p.diameter > 0.0)) throw fail("diameter must be > 0");
    p.position = {value[2], value[3], value[4]};
    for (int a = 0; a < 3; ++a) {
      if (!(p.position[a] >= 0.0 && p.position[a] < box_lengths[a])) {
        std::ostringstream msg;
        msg << "position "
            << "xyz"[a] << " = " << p.position[a] << " lies outside the box [0, " << box_lengths[a]
            << ") (box.lengths)";
        throw fail(msg.str());
      }
    }
    p.velocity = {value[5], value[6], value[7]};
    p.omega = {value[8], value[9], value[10]};
    particles.push_back(p);
  }
  if (!header_seen) throw SceneError(path + ": empty particle file (no header line)");
  if (particles.size() < 2)
    throw SceneError(path + ": needs at least 2 particles, found " + std::to_string(particles.size()));
  return particles;
}

void write_particle_csv(const std::string& path, std::vector<core::ParticleState> particles,
                        const std::vector<std::string>& comment) {
  std::sort(particles.begin(), particles.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
  AtomicFile file(path);
  std::ostream& out = file.stream();
  for (const auto& c : comment) out << "# " << c << "\n";
  out << kParticleCsvHeader << "\n";
  char buf[64];
  auto put = [&](double v) {
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    out.write(buf, r.ptr - buf);
  };
  for (const auto& p : particles) {
    out << p.id << ',';
    put(p.diameter);
    const core::Vec3* vecs[3] = {&p.position, &p.velocity, &p.omega};
    for (const auto* vec : vecs) {
      for (int a = 0; a < 3; ++a) {
        out << ',';
        put((*vec)[a]);
      }
    }
    out << '\n';
  }
  file.commit();
}

}  // namespace rheodem::io
