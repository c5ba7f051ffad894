#include "io/InitialFile.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string_view>

#include "core/Box.hpp"
#include "io/LammpsData.hpp"
#include "io/ParticleCsv.hpp"

namespace rheodem::io {

namespace {

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return std::string(s.substr(b, e - b + 1));
}

/// A line as a message quotes it: at most 60 characters, bytes that are not printable ASCII as '?'.
std::string excerpt(const std::string& line) {
  std::string out;
  for (const char c : line.substr(0, 60)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  return line.size() > 60 ? out + "..." : out;
}

bool has_csv_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".csv";
}

bool is_integer(std::string_view t) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  std::int64_t v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  return ec == std::errc() && ptr == t.data() + t.size();
}

/// What the start of a file shows about its format.
struct FileStart {
  std::size_t first_line_number = 0;  ///< 0: no line that is neither blank nor a '#' comment
  std::string first_line;             ///< that line, trimmed
  bool csv_header = false;            ///< it is the particle CSV header
  bool atoms_line = false;            ///< the LAMMPS header (after the title) has an `N atoms` line
};

/// Reads up to the first meaningful line and through the LAMMPS header as LammpsData.cpp splits it (text before
/// '#', blank-separated; the header ends at a line starting with a letter). A header is a few lines: the scan stops
/// after kHeaderLines of them, so that a large headerless CSV is not read to its end.
FileStart scan_file_start(std::istream& in) {
  constexpr std::size_t kHeaderLines = 1000;
  FileStart start;
  bool in_header = true;
  std::size_t header_lines = 0, number = 0;
  for (std::string text; std::getline(in, text);) {
    ++number;
    const std::string t = trim(text);
    if (start.first_line_number == 0 && !t.empty() && t[0] != '#') {
      start.first_line_number = number;
      start.first_line = t;
      start.csv_header = is_particle_csv_header(t);
      if (start.csv_header) return start;
    }
    if (number >= 2 && in_header) {  // line 1 is a LAMMPS file's title, whatever it says
      std::istringstream fields(text.substr(0, text.find('#')));
      std::vector<std::string> tokens;
      for (std::string token; fields >> token;) tokens.push_back(token);
      if (!tokens.empty()) {
        if (std::isalpha(static_cast<unsigned char>(tokens[0][0])) || ++header_lines > kHeaderLines) in_header = false;
        if (tokens.size() == 2 && tokens[1] == "atoms" && is_integer(tokens[0])) start.atoms_line = true;
      }
    }
    if (start.first_line_number != 0 && (!in_header || start.atoms_line)) break;
  }
  return start;
}

void check_is_readable_file(const std::string& path) {
  const std::string what = "initial.file '" + path + "'";
  std::error_code error;
  const auto status = std::filesystem::status(path, error);
  if (!std::filesystem::exists(status)) throw SceneError(what + " cannot be opened: no such file");
  if (std::filesystem::is_directory(status))
    throw SceneError(what + " is a directory, not a particle CSV or LAMMPS data file");
  if (!std::filesystem::is_regular_file(status))
    throw SceneError(what +
                     " is not a regular file (a device, pipe or socket): it is read twice, checked and then run");
}

}  // namespace

const char* format_name(InitialFormat format) {
  return format == InitialFormat::LammpsData ? "LAMMPS data file" : "particle CSV";
}

InitialFormatChoice detect_initial_format(const std::string& path) {
  check_is_readable_file(path);
  const std::string what = "initial.file '" + path + "'";
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(what + " cannot be opened: " + std::strerror(errno));
  const FileStart start = scan_file_start(in);
  const std::string header = kParticleCsvHeader;
  if (start.first_line_number == 0) {
    throw SceneError(what + " is empty: no line is neither blank nor a '#' comment (a particle CSV starts with the " +
                     "header " + header + ", a LAMMPS data file with a title and an 'N atoms' line)");
  }
  const std::string first = "line " + std::to_string(start.first_line_number) + ", '" + excerpt(start.first_line) + "'";
  if (start.csv_header)
    return {InitialFormat::ParticleCsv, "its first line that is neither blank nor a '#' comment is the CSV header"};
  if (start.atoms_line) return {InitialFormat::LammpsData, "it has no CSV header and its header has an 'N atoms' line"};
  const bool csv_name = has_csv_extension(path);
  if (csv_name || start.first_line.find(',') != std::string::npos) {
    throw SceneError(what + " was read as a particle CSV (" +
                     (csv_name ? "its name ends in .csv" : "its first line has commas") +
                     ", and it has no 'N atoms' line of a LAMMPS data file), but its first line that is neither "
                     "blank nor a '#' comment, " +
                     first + ", is not the header " + header);
  }
  throw SceneError(what + " is neither a particle CSV (its first line that is neither blank nor a '#' comment, " +
                   first + ", is not the header " + header +
                   ") nor a LAMMPS data file (no 'N atoms' line in its header, the lines after the title)");
}

InitialParticles read_initial_particles(const Scene& scene) {
  const InitialFormat format = scene.initial_lammps ? InitialFormat::LammpsData : InitialFormat::ParticleCsv;
  try {
    InitialParticles initial;
    if (scene.initial_lammps) {
      LammpsData data = read_lammps_data(scene.initial_file);
      initial.particles = std::move(data.particles);
      initial.lengths = data.lengths;
      initial.strain = data.strain;
    } else {
      initial.lengths = *scene.box_lengths;
      initial.strain = scene.box_strain;
      initial.particles = read_particle_csv(scene.initial_file, initial.lengths);
    }
    return initial;
  } catch (const SceneError& e) {
    const std::string why = scene.initial_format_reason.empty() ? "" : " (" + scene.initial_format_reason + ")";
    throw SceneError("initial.file read as a " + std::string(format_name(format)) + why + ": " + e.what());
  }
}

namespace {

/// Cells along one axis of the overlap search, and the (cell, image) pairs a cell's neighbours are.
struct AxisCells {
  int cells = 1;
  int images = 1;  ///< on a one-cell axis: the images −images … images are searched

  /// Neighbour (cell, image) pairs of cell c; returns how many were written to `out` (at most 2 · 4 + 1).
  int stencil(int c, std::array<std::pair<int, int>, 9>& out) const {
    int m = 0;
    if (cells == 1) {
      for (int e = -images; e <= images; ++e) out[static_cast<std::size_t>(m++)] = {0, e};
      return m;
    }
    for (int o = -1; o <= 1; ++o) {
      const int image = c + o < 0 ? -1 : (c + o >= cells ? 1 : 0);
      out[static_cast<std::size_t>(m++)] = {c + o - image * cells, image};
    }
    return m;
  }
};

/// Fractional coordinate wrapped into [0, 1).
double unit_wrap(double s) {
  s -= std::floor(s);
  return s >= 1.0 ? 0.0 : s;
}

}  // namespace

namespace {

/// Particles binned in fractional coordinates of the (tilted) cell.
struct CellList {
  std::array<AxisCells, 3> axis;
  std::vector<core::Vec3> s;                ///< fractional coordinates in [0, 1)
  std::vector<std::array<int, 3>> coord;    ///< cell of each particle per axis
  std::vector<std::size_t> start, members;  ///< members[start[c] .. start[c + 1]) lie in cell c

  std::size_t index(int cx, int cy, int cz) const {
    return (static_cast<std::size_t>(cx) * static_cast<std::size_t>(axis[1].cells) + static_cast<std::size_t>(cy)) *
               static_cast<std::size_t>(axis[2].cells) +
           static_cast<std::size_t>(cz);
  }
};

/// Two spheres touch only closer than d_max. Cells are slabs between lattice planes at least d_max thick (face
/// spacing / cells), so touching pairs lie in neighbouring cells whatever the tilt; at most ~8 N cells. An axis too
/// short for two cells is one cell searched over its images (at most 4 a side: a box that small is refused by the
/// engine's box check anyway, which is what a miss there would meet).
CellList bin_particles(const std::vector<core::ParticleState>& ps, const core::Box& box, double d_max) {
  CellList list;
  const core::Vec3 spacing = box.face_spacing();
  const double cap = std::max(1.0, std::floor(std::cbrt(8.0 * static_cast<double>(ps.size()))));
  for (std::size_t a = 0; a < 3; ++a) {
    list.axis[a].cells = static_cast<int>(std::clamp(std::floor(spacing[static_cast<int>(a)] / d_max), 1.0, cap));
    list.axis[a].images = std::clamp(static_cast<int>(std::ceil(d_max / spacing[static_cast<int>(a)])), 1, 4);
  }
  const std::size_t n_cells = list.index(list.axis[0].cells - 1, list.axis[1].cells - 1, list.axis[2].cells - 1) + 1;
  list.s.resize(ps.size());
  list.coord.resize(ps.size());
  list.start.assign(n_cells + 1, 0);
  std::vector<std::size_t> cell_of(ps.size());
  for (std::size_t i = 0; i < ps.size(); ++i) {
    const core::Vec3 f = box.to_fractional(ps[i].position);
    for (std::size_t a = 0; a < 3; ++a) {
      const int n = list.axis[a].cells;
      list.s[i][static_cast<int>(a)] = unit_wrap(f[static_cast<int>(a)]);
      list.coord[i][a] = std::min(static_cast<int>(list.s[i][static_cast<int>(a)] * n), n - 1);
    }
    cell_of[i] = list.index(list.coord[i][0], list.coord[i][1], list.coord[i][2]);
    ++list.start[cell_of[i] + 1];
  }
  for (std::size_t c = 0; c < n_cells; ++c) list.start[c + 1] += list.start[c];
  std::vector<std::size_t> fill(list.start.begin(), list.start.end() - 1);
  list.members.resize(ps.size());
  for (std::size_t i = 0; i < ps.size(); ++i) list.members[fill[cell_of[i]]++] = i;
  return list;
}

}  // namespace

WorstOverlap largest_overlap(const InitialParticles& initial, double limit) {
  const auto& ps = initial.particles;
  WorstOverlap worst;
  if (ps.size() < 2) return worst;
  const core::Box box(initial.lengths, 0.0, initial.strain);
  double d_max = 0.0;
  for (const auto& p : ps) d_max = std::max(d_max, p.diameter);
  const CellList cells = bin_particles(ps, box, d_max);
  const core::Vec3& L = initial.lengths;
  const double tilt = box.tilt();
  std::array<std::array<std::pair<int, int>, 9>, 3> st{};
  for (std::size_t i = 0; i < ps.size(); ++i) {
    int m[3];
    for (std::size_t a = 0; a < 3; ++a) m[a] = cells.axis[a].stencil(cells.coord[i][a], st[a]);
    for (int bx = 0; bx < m[0]; ++bx)
      for (int by = 0; by < m[1]; ++by)
        for (int bz = 0; bz < m[2]; ++bz) {
          const auto [cx, ix] = st[0][static_cast<std::size_t>(bx)];
          const auto [cy, iy] = st[1][static_cast<std::size_t>(by)];
          const auto [cz, iz] = st[2][static_cast<std::size_t>(bz)];
          const std::size_t c = cells.index(cx, cy, cz);
          for (std::size_t k = cells.start[c]; k < cells.start[c + 1]; ++k) {
            const std::size_t j = cells.members[k];
            if (j <= i) continue;  // each pair once, from its lower index, under each image
            const core::Vec3 ds{cells.s[j].x + ix - cells.s[i].x, cells.s[j].y + iy - cells.s[i].y,
                                cells.s[j].z + iz - cells.s[i].z};
            const core::Vec3 d{L.x * ds.x + tilt * ds.y, L.y * ds.y, L.z * ds.z};
            const double di = ps[i].diameter, dj = ps[j].diameter;
            const double fraction = (0.5 * (di + dj) - norm(d)) * (di + dj) / (di * dj);
            if (fraction > limit) ++worst.pairs_beyond;
            if (fraction > worst.fraction) worst = {fraction, ps[i].id, ps[j].id, worst.pairs_beyond};
          }
        }
  }
  return worst;
}

namespace {

std::string number_text(double v) {
  std::ostringstream out;
  out.precision(6);
  out << v;
  return out.str();
}

void check_against_scene_keys(const InitialParticles& initial, const Scene& scene, const std::string& what) {
  const std::size_t n = initial.particles.size();
  if (scene.count_must_match_file && scene.count != n) {
    throw SceneError("particles.count = " + std::to_string(scene.count) + " is given with " + what + ", which holds " +
                     std::to_string(n) + " particles: the count would be ignored; remove particles.count (or make it " +
                     std::to_string(n) + ")");
  }
  double solid = 0.0;
  for (const auto& p : initial.particles) solid += std::numbers::pi / 6.0 * p.diameter * p.diameter * p.diameter;
  const double phi = solid / (initial.lengths.x * initial.lengths.y * initial.lengths.z);
  // The file's own φ to the digits a written box keeps (final_state.csv: 17); 1e-6 allows a box typed by hand.
  if (scene.phi_must_match_file && !(std::abs(scene.phi - phi) <= 1e-6 * phi)) {
    throw SceneError("packing.phi = " + number_text(scene.phi) + " is given with " + what +
                     ", whose particles fill phi = " + number_text(phi) +
                     " of their box: packing.phi would be ignored; remove it (the file and its box set phi)");
  }
}

void check_velocities(const InitialParticles& initial, const Scene& scene, const std::string& what) {
  double d_min = initial.particles.front().diameter;
  for (const auto& p : initial.particles) d_min = std::min(d_min, p.diameter);
  const double dt = scene.simulation_params(d_min).dt;
  const core::Box box(initial.lengths, scene.gammadot_hat, initial.strain);
  // The engine stops when a particle's non-affine displacement since the last list build exceeds run.skin; one
  // step at the initial velocity relative to the streaming flow u(y) that does so is sure to stop it at step 1.
  double worst = -1.0;
  std::size_t at = 0;
  for (std::size_t i = 0; i < initial.particles.size(); ++i) {
    const auto& p = initial.particles[i];
    const double step = norm(p.velocity - box.streaming_velocity(p.position.y)) * dt;
    if (step > worst) {
      worst = step;
      at = i;
    }
  }
  if (worst <= scene.skin) return;
  const auto& p = initial.particles[at];
  const core::Vec3 u = box.streaming_velocity(p.position.y);
  throw SceneError("particle " + std::to_string(p.id) + " of " + what + " has velocity (" + number_text(p.velocity.x) +
                   ", " + number_text(p.velocity.y) + ", " + number_text(p.velocity.z) + "), " +
                   number_text(norm(p.velocity - u)) + " off the streaming flow: at dt = " + number_text(dt) +
                   (scene.dt ? " (run.dt)" : " (automatic)") + " it moves " + number_text(worst) +
                   " d_s in one step, more than run.skin = " + number_text(scene.skin) +
                   ", and would outrun the neighbour list at the first step; check the file's velocities (units "
                   "sqrt(k_n / (rho d_s)))");
}

}  // namespace

void check_initial_particles(const InitialParticles& initial, const Scene& scene) {
  const std::string what = "initial.file '" + scene.initial_file + "'";
  const core::Vec3& L = initial.lengths;
  if (!(L.x <= kMaxBoxEdge && L.y <= kMaxBoxEdge && L.z <= kMaxBoxEdge)) {
    throw SceneError("the box of " + what + " is " + number_text(L.x) + " x " + number_text(L.y) + " x " +
                     number_text(L.z) + " d_s; each edge must be at most 1e4 d_s");
  }
  check_against_scene_keys(initial, scene, what);
  const WorstOverlap overlap = largest_overlap(initial, scene.max_overlap);
  if (overlap.fraction > scene.max_overlap) {
    throw SceneError("particles " + std::to_string(overlap.id_i) + " and " + std::to_string(overlap.id_j) + " of " +
                     what + " overlap by " + number_text(overlap.fraction) + " d_ij (d_ij = d_i d_j / (d_i + d_j); " +
                     std::to_string(overlap.pairs_beyond) +
                     " pair(s) beyond the limit), more than run.max_overlap = " + number_text(scene.max_overlap) +
                     ": the run would stop at its first step; move them apart (or raise run.max_overlap)");
  }
  check_velocities(initial, scene, what);
}

}  // namespace rheodem::io
