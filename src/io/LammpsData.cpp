#include "io/LammpsData.hpp"

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <optional>
#include <sstream>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/Box.hpp"
#include "io/Scene.hpp"

namespace rheodem::io {

namespace {

/// One line of the file without its comment, split at blanks, with what the comment said.
struct Line {
  std::size_t number = 0;  ///< 1-based, for messages
  std::vector<std::string> tokens;
  std::string comment;  ///< text after '#', trimmed
};

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return std::string(s.substr(b, e - b + 1));
}

Line split_line(const std::string& text, std::size_t number) {
  Line line;
  line.number = number;
  const auto hash = text.find('#');
  if (hash != std::string::npos) line.comment = trim(std::string_view(text).substr(hash + 1));
  std::istringstream in(text.substr(0, hash));
  for (std::string token; in >> token;) line.tokens.push_back(token);
  return line;
}

/// A header line and a section body line start with a number; a section keyword (Atoms, Pair Coeffs, …) with a
/// letter.
bool is_keyword(const Line& line) {
  return !line.tokens.empty() && std::isalpha(static_cast<unsigned char>(line.tokens[0][0]));
}

std::string keyword_of(const Line& line) {
  std::string k;
  for (const auto& t : line.tokens) k += (k.empty() ? "" : " ") + t;
  return k;
}

std::optional<double> to_double(std::string_view t) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (ec != std::errc() || ptr != t.data() + t.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<std::int64_t> to_int(std::string_view t) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  std::int64_t v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (ec != std::errc() || ptr != t.data() + t.size()) return std::nullopt;
  return v;
}

class Reader {
 public:
  explicit Reader(std::string path) : path_(std::move(path)) {}

  SceneError fail(std::size_t line, const std::string& why) const {
    return SceneError(path_ + ":" + std::to_string(line) + ": " + why);
  }

  double number(const Line& line, std::size_t k, const char* what) const {
    const auto v = to_double(line.tokens[k]);
    if (!v)
      throw fail(line.number, std::string(what) + " (column " + std::to_string(k + 1) + ", '" + line.tokens[k] +
                                  "') is not a finite number");
    return *v;
  }

  std::int64_t integer(const Line& line, std::size_t k, const char* what) const {
    const auto v = to_int(line.tokens[k]);
    if (!v)
      throw fail(line.number, std::string(what) + " (column " + std::to_string(k + 1) + ", '" + line.tokens[k] +
                                  "') is not an integer");
    return *v;
  }

  std::int64_t atom_id(const Line& line) const {
    const std::int64_t id = integer(line, 0, "atom-ID");
    if (id < 1 || id >= (std::int64_t{1} << 32)) throw fail(line.number, "atom-ID must be an integer in [1, 2^32)");
    return id;
  }

  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

/// A section: its keyword line and the non-blank lines after it up to the next keyword.
struct Section {
  Line keyword;
  std::vector<Line> body;
  bool at_end_of_file = false;  ///< the file ended inside this section
};

/// The non-blank lines after the title line (always skipped, as LAMMPS does), comments split off; `last_line` is
/// the number of the file's last line.
std::vector<Line> read_lines(const std::string& path, std::size_t& last_line) {
  std::ifstream in(path);
  if (!in) throw SceneError("LAMMPS data file '" + path + "' cannot be opened");
  std::vector<Line> lines;
  std::string text;
  if (!std::getline(in, text)) throw SceneError(path + ": empty file (a LAMMPS data file starts with a title line)");
  last_line = 1;
  while (std::getline(in, text)) {
    Line line = split_line(text, ++last_line);
    if (!line.tokens.empty()) lines.push_back(std::move(line));
  }
  return lines;
}

/// What the header says: the atom count, the box bounds and the tilt factors.
struct Header {
  std::optional<std::int64_t> n_atoms;
  std::optional<double> lo[3], hi[3];
  double tilt[3] = {0.0, 0.0, 0.0};  // xy xz yz
  std::size_t tilt_line = 0;
};

constexpr const char* kAxis[3][2] = {{"xlo", "xhi"}, {"ylo", "yhi"}, {"zlo", "zhi"}};

void read_header_line(const Reader& reader, const Line& line, Header& h) {
  const auto& t = line.tokens;
  if (t.size() == 2 && t[1] == "atoms") {
    h.n_atoms = reader.integer(line, 0, "the atom count");
    if (*h.n_atoms < 2) throw reader.fail(line.number, "needs at least 2 atoms, the header says " + t[0]);
    return;
  }
  for (int a = 0; a < 3; ++a) {
    if (t.size() == 4 && t[2] == kAxis[a][0] && t[3] == kAxis[a][1]) {
      h.lo[a] = reader.number(line, 0, kAxis[a][0]);
      h.hi[a] = reader.number(line, 1, kAxis[a][1]);
      if (!(*h.hi[a] > *h.lo[a]))
        throw reader.fail(line.number, std::string(kAxis[a][1]) + " must be greater than " + kAxis[a][0]);
    }
  }
  if (t.size() == 6 && t[3] == "xy" && t[4] == "xz" && t[5] == "yz") {
    h.tilt[0] = reader.number(line, 0, "xy");
    h.tilt[1] = reader.number(line, 1, "xz");
    h.tilt[2] = reader.number(line, 2, "yz");
    h.tilt_line = line.number;
  }
  // Every other header line (atom types, bonds, extra … per atom, ellipsoids, …) is not needed for spheres.
}

/// The header: lines starting with a number from lines[i] up to the first section keyword (i is left there).
Header read_header(const Reader& reader, const std::vector<Line>& lines, std::size_t& i, std::size_t last_line) {
  Header h;
  for (; i < lines.size() && !is_keyword(lines[i]); ++i) read_header_line(reader, lines[i], h);
  const std::size_t header_end = i < lines.size() ? lines[i].number : last_line;
  if (!h.n_atoms) {
    throw reader.fail(header_end,
                      "no 'N atoms' line in the header: this is neither a particle CSV (whose first line after the "
                      "'#' comments is the header id,diameter,x,y,z,vx,vy,vz,wx,wy,wz) nor a LAMMPS data file");
  }
  for (int a = 0; a < 3; ++a) {
    if (!h.lo[a])
      throw reader.fail(header_end, std::string("no '") + kAxis[a][0] + " " + kAxis[a][1] + "' line in the header");
  }
  if (h.tilt[1] != 0.0 || h.tilt[2] != 0.0) {
    throw reader.fail(h.tilt_line,
                      "tilt factors xz and yz must be 0 (rheodem shears in the xy plane only), found xz = " +
                          std::to_string(h.tilt[1]) + ", yz = " + std::to_string(h.tilt[2]));
  }
  return h;
}

/// The header's box in `data` (origin, lengths, the file's tilt and the strain of rheodem's equivalent cell).
void set_box(const Reader& reader, const Header& h, LammpsData& data) {
  data.origin = {*h.lo[0], *h.lo[1], *h.lo[2]};
  data.lengths = {*h.hi[0] - *h.lo[0], *h.hi[1] - *h.lo[1], *h.hi[2] - *h.lo[2]};
  data.file_tilt = h.tilt[0];
  const core::Vec3& length = data.lengths;
  // LAMMPS refuses |xy| > Lx/2 unless told `box tilt large`; such a cell is the same lattice as the one whose a2 is
  // reduced by a multiple of a1, which rheodem's Box requires.
  // std::remainder is exact (a huge tilt minus round(tilt / Lx) Lx is not: it left a tilt far beyond Lx / 2, and the
  // loop below then stepped one ulp at a time for ever); the loop only mends the rounding of the division by Ly.
  double reduced_tilt = h.tilt[0];
  if (std::abs(reduced_tilt) > 0.5 * length.x) reduced_tilt = std::remainder(reduced_tilt, length.x);
  data.strain = reduced_tilt / length.y;
  for (int ulp = 0; ulp < 8 && std::abs(data.strain * length.y) > 0.5 * length.x; ++ulp)
    data.strain = std::nextafter(data.strain, 0.0);
  if (std::abs(data.strain * length.y) > 0.5 * length.x || !std::isfinite(data.strain))
    throw reader.fail(h.tilt_line, "the tilt xy = " + std::to_string(h.tilt[0]) + " cannot be reduced into the box");
}

/// The sections from lines[i] on.
std::vector<Section> split_sections(const std::vector<Line>& lines, std::size_t i) {
  std::vector<Section> sections;
  for (; i < lines.size(); ++i) {
    if (is_keyword(lines[i])) {
      sections.push_back({lines[i], {}, false});
    } else {
      sections.back().body.push_back(lines[i]);
    }
  }
  if (!sections.empty()) sections.back().at_end_of_file = true;
  return sections;
}

/// The Atoms section (required) and the Velocities section (optional, else null), each at most once.
std::pair<const Section*, const Section*> find_atoms_and_velocities(const Reader& reader,
                                                                    const std::vector<Section>& sections,
                                                                    std::size_t last_line) {
  const Section* atoms = nullptr;
  const Section* velocities = nullptr;
  for (const auto& s : sections) {
    const std::string keyword = keyword_of(s.keyword);
    const Section** slot = keyword == "Atoms" ? &atoms : keyword == "Velocities" ? &velocities : nullptr;
    if (!slot) continue;  // Masses, Pair Coeffs, fix sections, …: not needed
    if (*slot) throw reader.fail(s.keyword.number, "a second " + keyword + " section");
    *slot = &s;
  }
  if (!atoms) throw reader.fail(last_line, "the file has no Atoms section (truncated file?)");
  return {atoms, velocities};
}

/// A section has one line per atom.
void check_count(const Reader& reader, const Section& s, const char* name, std::int64_t n_atoms,
                 std::size_t last_line) {
  const auto n = static_cast<std::int64_t>(s.body.size());
  if (n == n_atoms) return;
  if (n < n_atoms && s.at_end_of_file) {
    throw reader.fail(last_line, std::string("the file ends after ") + std::to_string(n) + " lines of the " + name +
                                     " section, the header says " + std::to_string(n_atoms) +
                                     " atoms (truncated file?)");
  }
  throw reader.fail(s.keyword.number, std::string("the ") + name + " section has " + std::to_string(n) +
                                          " lines, the header says " + std::to_string(n_atoms) + " atoms");
}

/// The position `x` an Atoms line gives, in rheodem's cell `box` (of the same lattice as the file's).
core::Vec3 atom_position(const Reader& reader, const Line& line, std::int64_t id, const core::Vec3& x,
                         const LammpsData& data, const core::Box& box) {
  const core::Vec3& length = data.lengths;
  // Fractional coordinates in the file's cell x = xlo + Lx s_x + xy s_y (with the tilt as given).
  const double sy = (x.y - data.origin.y) / length.y;
  const core::Vec3 s{(x.x - data.origin.x - data.file_tilt * sy) / length.x, sy, (x.z - data.origin.z) / length.z};
  for (int a = 0; a < 3; ++a) {
    if (!(s[a] >= -kLammpsBoxTolerance && s[a] <= 1.0 + kLammpsBoxTolerance)) {
      std::ostringstream msg;
      msg.precision(10);
      msg << "atom " << id << " at (" << x.x << ", " << x.y << ", " << x.z << ") lies outside the box of the header"
          << " (fractional coordinate s_"
          << "xyz"[a] << " = " << s[a] << ", allowed [0, 1] within " << kLammpsBoxTolerance << ")";
      throw reader.fail(line.number, msg.str());
    }
  }
  // Same fractional coordinates in rheodem's cell (sheared about its mid-plane), a translation by (xlo + xy/2,
  // ylo, zlo). A position already in the primary cell is kept bit for bit; one on or past a face by round-off,
  // or in a cell whose tilt was reduced, is wrapped.
  core::Vec3 position{x.x - data.origin.x - 0.5 * box.tilt(), x.y - data.origin.y, x.z - data.origin.z};
  const core::Vec3 t = box.to_fractional(position);
  if (!(t.x >= 0.0 && t.x < 1.0 && t.y >= 0.0 && t.y < 1.0 && t.z >= 0.0 && t.z < 1.0)) box.wrap(position);
  return position;
}

/// The columns of an Atoms line, checked: the particle (id, diameter) and the position as the file gives it.
std::pair<core::ParticleState, core::Vec3> read_atom_line(const Reader& reader, const Line& line) {
  const std::size_t columns = line.tokens.size();
  if (columns != 7 && columns != 10) {
    throw reader.fail(line.number, "an Atoms line has " + std::to_string(columns) +
                                       " columns; atom_style sphere has 7 (atom-ID atom-type diameter density x y "
                                       "z) or 10 (the same and image flags ix iy iz)");
  }
  core::ParticleState p;
  p.id = reader.atom_id(line);
  reader.integer(line, 1, "atom-type");
  p.diameter = reader.number(line, 2, "diameter");
  if (!(p.diameter > 0.0)) throw reader.fail(line.number, "diameter must be > 0, found " + line.tokens[2]);
  // The density (column 4) must be a number, but masses come from ρ = 1 (docs/model.md §M1): only the diameter
  // of a sphere matters to rheodem, whatever densities the file gives.
  reader.number(line, 3, "density");
  const core::Vec3 x{reader.number(line, 4, "x"), reader.number(line, 5, "y"), reader.number(line, 6, "z")};
  for (std::size_t k = 7; k < columns; ++k) reader.integer(line, k, "image flag");  // checked, not used
  return {p, x};
}

void check_atom_style(const Reader& reader, const Section& atoms) {
  if (!atoms.keyword.comment.empty() && atoms.keyword.comment != "sphere") {
    throw reader.fail(atoms.keyword.number, "the Atoms section is for atom_style " + atoms.keyword.comment +
                                                "; rheodem reads atom_style sphere only");
  }
}

/// The particles of the Atoms section; index_of maps an atom-ID to its place in data.particles.
void read_atoms(const Reader& reader, const Section& atoms, LammpsData& data,
                std::unordered_map<std::int64_t, std::size_t>& index_of) {
  const core::Box box(data.lengths, 0.0, data.strain);
  data.particles.reserve(atoms.body.size());
  for (const Line& line : atoms.body) {
    auto [p, x] = read_atom_line(reader, line);
    if (!index_of.emplace(p.id, data.particles.size()).second)
      throw reader.fail(line.number, "duplicate atom-ID " + std::to_string(p.id));
    p.position = atom_position(reader, line, p.id, x, data, box);
    data.particles.push_back(p);
  }
}

void read_velocities(const Reader& reader, const Section& velocities, LammpsData& data,
                     const std::unordered_map<std::int64_t, std::size_t>& index_of) {
  std::vector<bool> seen(data.particles.size(), false);
  for (const Line& line : velocities.body) {
    if (line.tokens.size() != 7) {
      throw reader.fail(line.number, "a Velocities line has " + std::to_string(line.tokens.size()) +
                                         " columns; atom_style sphere has 7 (atom-ID vx vy vz wx wy wz)");
    }
    const std::int64_t id = reader.atom_id(line);
    const auto it = index_of.find(id);
    if (it == index_of.end()) throw reader.fail(line.number, "atom-ID " + std::to_string(id) + " is not in Atoms");
    if (seen[it->second]) throw reader.fail(line.number, "duplicate atom-ID " + std::to_string(id) + " in Velocities");
    seen[it->second] = true;
    core::ParticleState& p = data.particles[it->second];
    p.velocity = {reader.number(line, 1, "vx"), reader.number(line, 2, "vy"), reader.number(line, 3, "vz")};
    p.omega = {reader.number(line, 4, "wx"), reader.number(line, 5, "wy"), reader.number(line, 6, "wz")};
  }
  data.has_velocities = true;
}

}  // namespace

LammpsData read_lammps_data(const std::string& path) {
  const Reader reader(path);
  std::size_t last_line = 0;
  const std::vector<Line> lines = read_lines(path, last_line);
  std::size_t i = 0;
  const Header header = read_header(reader, lines, i, last_line);
  LammpsData data;
  set_box(reader, header, data);
  const std::vector<Section> sections = split_sections(lines, i);
  const auto [atoms, velocities] = find_atoms_and_velocities(reader, sections, last_line);
  check_atom_style(reader, *atoms);
  check_count(reader, *atoms, "Atoms", *header.n_atoms, last_line);
  std::unordered_map<std::int64_t, std::size_t> index_of;
  read_atoms(reader, *atoms, data, index_of);
  if (velocities) {
    check_count(reader, *velocities, "Velocities", *header.n_atoms, last_line);
    read_velocities(reader, *velocities, data, index_of);
  }
  return data;
}

}  // namespace rheodem::io
