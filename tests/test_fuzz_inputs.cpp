// Fuzzing the input readers: random mutations of valid scenes, particle CSVs and LAMMPS data files (byte flips,
// truncations, duplicated, deleted and swapped lines, numbers replaced by huge, negative, nan, inf or garbage
// values, keys swapped). In process, each reader must either succeed or throw io::SceneError: never another
// exception, a crash or a hang. Through the real executable (a smaller sample), a run must exit 0 or 2, with
// exactly one "rheodem: error:" line and no output directory on 2.
//
// Seeded and reproducible: RHEODEM_FUZZ_SEED picks the seed (printed at the start), RHEODEM_FUZZ_CASE runs that one
// case only and prints its input. A failure names the seed, the case and its mutations, and shows the input.
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <typeinfo>
#include <vector>

#include "RunSupport.hpp"
#include "core/Random.hpp"
#include "io/InitialFile.hpp"
#include "io/LammpsData.hpp"
#include "io/ParticleCsv.hpp"
#include "io/Scene.hpp"

using namespace rheodem;

namespace {

constexpr std::uint64_t kDefaultSeed = 20261214;

std::uint64_t fuzz_seed() {
  const char* text = std::getenv("RHEODEM_FUZZ_SEED");
  return text ? std::strtoull(text, nullptr, 10) : kDefaultSeed;
}

/// The one case to run (RHEODEM_FUZZ_CASE), if any.
std::optional<int> only_case() {
  const char* text = std::getenv("RHEODEM_FUZZ_CASE");
  if (!text) return std::nullopt;
  return std::atoi(text);
}

// ---- valid inputs ----------------------------------------------------------------------------------------------

std::string valid_csv() {
  std::ostringstream csv;
  csv << "# box lx=10 ly=10 lz=10 strain=0.1\n" << io::kParticleCsvHeader << "\n";
  int id = 0;
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j)
      for (int k = 0; k < 4; ++k, ++id)
        csv << id << "," << (id % 3 == 0 ? 1.4 : 1.0) << "," << 1 + 2 * i << "," << 1.5 + 2 * j << "," << 1 + 2.5 * k
            << "," << 0.001 * (j - 2) << ",0," << 1e-4 * id << ",0,0," << -5e-4 << "\n";
  return csv.str();
}

std::string valid_lammps() {
  std::ostringstream data;
  data << "LAMMPS data file via write_data\n\n64 atoms\n2 atom types\n\n-1 9 xlo xhi\n0 10 ylo yhi\n2 12 zlo zhi\n"
          "1.5 0 0 xy xz yz\n\nMasses\n\n1 0.5236\n2 1.4368\n\nAtoms # sphere\n\n";
  for (int id = 1; id <= 64; ++id) {
    const int i = (id - 1) % 4, j = (id - 1) / 4 % 4, k = (id - 1) / 16;
    const double y = 1.25 + 2.5 * j;
    data << id << " " << 1 + id % 2 << " " << (id % 2 ? 1.0 : 1.4) << " 1 " << -1 + 1.25 + 2.5 * i + 1.5 * y / 10 << " "
         << y << " " << 3.25 + 2.5 * k << " 0 0 0\n";
  }
  data << "\nVelocities\n\n";
  for (int id = 1; id <= 64; ++id) data << id << " " << 1e-3 * (id % 5) << " 0 -1e-3 0 0.01 0\n";
  return data.str();
}

/// A scene with every section, for the in-process reader (`csv`: an initial.file to point at, or empty).
std::string valid_scene(const std::string& csv) {
  // With explicit particles the packing keys would be ignored, which is an error: then [initial] instead.
  std::string scene = csv.empty() ? "# a scene with every section\n[particles]\ncount = 100\nseed = 3\n"
                                    "size_ratio = 1.4\n[packing]\nphi = 0.5\n"
                                  : "# explicit particles\n[initial]\nfile = \"" + csv + "\"\n";
  scene +=
      "[box]\nlengths = [10, 10, 10]\nstrain = 0.1\n[contact]\nmu_p = 1.0\nkt_over_kn = 0.2857\n"
      "[fluid]\neta_hat = 2.15e-3\ntangential = true\nsurface_velocity = true\nh_inner = 0.001\nh_outer = 0.05\n"
      "[shear]\ngammadot_hat = 1e-3\n[run]\nsteps = 200\ndiscard_steps = 50\nskin = 0.1\nsample_every = 10\n"
      "max_overlap = 0.5\nprogress_seconds = 0\n[parallel]\ndeterministic = false\ndecomposition = \"cartesian\"\n"
      "rebalance_every = 50\nrebalance_threshold = 1.1\n[output]\ntrajectory_strain = 0.05\nobservables_every = 20\n"
      "pairs_every = 0\ncheckpoint_every = 0\ncheckpoint_seconds = 1800\n";
  return scene;
}

/// The scene of the process-level sample: small, sheared, one step (--set run.steps=1).
const char* kRunScene =
    "[particles]\ncount = 100\nseed = 3\n[packing]\nphi = 0.5\n[fluid]\neta_hat = 2.15e-3\n[shear]\n"
    "gammadot_hat = 1e-3\n[run]\nsample_every = 1\nprogress_seconds = 0\n[output]\ntrajectory_every = 1\n";

// ---- mutations -------------------------------------------------------------------------------------------------

std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::string join_lines(const std::vector<std::string>& lines) {
  std::string text;
  for (const auto& l : lines) text += l + "\n";
  return text;
}

/// Spans [begin, end) of the numbers in `text` (digits with sign, point and exponent).
std::vector<std::pair<std::size_t, std::size_t>> number_spans(const std::string& text) {
  std::vector<std::pair<std::size_t, std::size_t>> spans;
  for (std::size_t i = 0; i < text.size();) {
    if (!std::isdigit(static_cast<unsigned char>(text[i]))) {
      ++i;
      continue;
    }
    std::size_t b = i;
    if (b > 0 && (text[b - 1] == '-' || text[b - 1] == '.')) --b;
    while (i < text.size() && (std::isdigit(static_cast<unsigned char>(text[i])) || text[i] == '.' || text[i] == 'e' ||
                               ((text[i] == '-' || text[i] == '+') && text[i - 1] == 'e')))
      ++i;
    spans.emplace_back(b, i);
  }
  return spans;
}

const std::vector<std::string> kNastyNumbers = {"1e300",
                                                "-1e300",
                                                "nan",
                                                "inf",
                                                "-inf",
                                                "-1",
                                                "0",
                                                "-0",
                                                "garbage",
                                                "99999999999999999999",
                                                "9223372036854775807",
                                                "-9223372036854775808",
                                                "4294967296",
                                                "1e-300",
                                                "",
                                                "0x10",
                                                "+5",
                                                "1,2",
                                                "1e",
                                                "--3",
                                                "2.5"};

/// One random mutation of `text`; appends what it did to `log`.
std::string mutate_once(const std::string& text, core::Random& rng, std::string& log) {
  std::vector<std::string> lines = split_lines(text);
  const auto pick = [&](std::size_t n) { return static_cast<std::size_t>(rng.below(std::max<std::size_t>(n, 1))); };
  switch (rng.below(8)) {
    case 0: {  // byte flip
      if (text.empty()) return text;
      std::string t = text;
      const std::size_t at = pick(t.size());
      t[at] = static_cast<char>(t[at] ^ static_cast<char>(1 + rng.below(255)));
      log += "flip byte " + std::to_string(at) + "; ";
      return t;
    }
    case 1: {  // truncation
      const std::size_t at = pick(text.size() + 1);
      log += "truncate at " + std::to_string(at) + "; ";
      return text.substr(0, at);
    }
    case 2: {  // duplicated line
      if (lines.empty()) return text;
      const std::size_t at = pick(lines.size());
      lines.insert(lines.begin() + static_cast<std::ptrdiff_t>(pick(lines.size() + 1)), lines[at]);
      log += "duplicate line " + std::to_string(at + 1) + "; ";
      return join_lines(lines);
    }
    case 3: {  // deleted line
      if (lines.empty()) return text;
      const std::size_t at = pick(lines.size());
      lines.erase(lines.begin() + static_cast<std::ptrdiff_t>(at));
      log += "delete line " + std::to_string(at + 1) + "; ";
      return join_lines(lines);
    }
    case 4:
    case 5: {  // a number replaced (twice as likely: the values are where the ranges are)
      const auto spans = number_spans(text);
      if (spans.empty()) return text;
      const auto [b, e] = spans[pick(spans.size())];
      const std::string& by = kNastyNumbers[pick(kNastyNumbers.size())];
      log += "number '" + text.substr(b, e - b) + "' -> '" + by + "'; ";
      return text.substr(0, b) + by + text.substr(e);
    }
    case 6: {  // two lines swapped (for a scene: keys between sections; for data files: sections and rows)
      if (lines.size() < 2) return text;
      const std::size_t a = pick(lines.size()), b = pick(lines.size());
      std::swap(lines[a], lines[b]);
      log += "swap lines " + std::to_string(a + 1) + " and " + std::to_string(b + 1) + "; ";
      return join_lines(lines);
    }
    default: {  // the key (or first word) of two lines swapped
      if (lines.size() < 2) return text;
      const std::size_t a = pick(lines.size()), b = pick(lines.size());
      auto head = [](const std::string& l) { return l.substr(0, l.find_first_of(" =,")); };
      const std::string ha = head(lines[a]), hb = head(lines[b]);
      lines[a] = hb + lines[a].substr(ha.size());
      lines[b] = ha + lines[b].substr(hb.size());
      log += "swap keys of lines " + std::to_string(a + 1) + " and " + std::to_string(b + 1) + "; ";
      return join_lines(lines);
    }
  }
}

struct Mutant {
  std::string text, log;
};

/// Case `index` of `seed`: 1 – `most` mutations of `base`, the same on every machine (core::Random is specified).
Mutant mutant(const std::string& base, std::uint64_t seed, int index, std::uint64_t most = 3) {
  core::Random rng(seed * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(index));
  Mutant m{base, ""};
  const auto count = 1 + rng.below(most);
  for (std::uint64_t k = 0; k < count; ++k) m.text = mutate_once(m.text, rng, m.log);
  return m;
}

std::string shown(const std::string& text) {
  return text.size() > 3000 ? text.substr(0, 3000) + "\n[... " + std::to_string(text.size() - 3000) + " more bytes]"
                            : text;
}

std::filesystem::path fuzz_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("rheodem-fuzz-" + name);
  std::filesystem::create_directories(dir);
  return dir;
}

void write_file(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

/// Runs `reader` on every case; each must return or throw io::SceneError, within a second. The case under way is
/// kept in rheodem-fuzz-cases/<what>.txt (temporary directory), which names it after a crash.
template <class Reader>
void fuzz_in_process(const std::string& what, const std::string& base, int cases, Reader reader) {
  const auto breadcrumb = fuzz_dir("cases") / (what + ".txt");
  const std::uint64_t seed = fuzz_seed();
  std::cout << "fuzz " << what << ": seed " << seed << ", " << cases << " cases (RHEODEM_FUZZ_SEED, RHEODEM_FUZZ_CASE)"
            << std::endl;
  int refused = 0;
  for (int index = 0; index < cases; ++index) {
    if (only_case() && *only_case() != index) continue;
    const Mutant m = mutant(base, seed, index);
    write_file(breadcrumb, "seed " + std::to_string(seed) + " case " + std::to_string(index) + ": " + m.log + "\n");
    if (only_case()) std::cout << "case " << index << ": " << m.log << "\n" << m.text << std::endl;
    std::string failure;
    const auto start = std::chrono::steady_clock::now();
    try {
      reader(m.text);
    } catch (const io::SceneError&) {
      ++refused;
    } catch (const std::exception& e) {
      failure = std::string("threw ") + typeid(e).name() + ": " + e.what();
    } catch (...) {
      failure = "threw something that is not a std::exception";
    }
    if (std::chrono::steady_clock::now() - start > std::chrono::seconds(1)) failure += " took more than a second";
    if (!failure.empty()) {
      FAIL_CHECK(what << " case " << index << " of seed " << seed << " (" << m.log << "): " << failure << "\ninput:\n"
                      << shown(m.text));
    }
  }
  std::cout << "fuzz " << what << ": " << refused << " of " << cases << " refused with io::SceneError" << std::endl;
  if (!only_case()) CHECK(refused > cases / 10);  // the mutations do reach the checks
}

}  // namespace

TEST_CASE("fuzz: the scene reader accepts or throws SceneError, for thousands of mutated scenes", "[fuzz]") {
  const auto dir = fuzz_dir("scene");
  const std::string csv = (dir / "particles.csv").string();
  write_file(csv, valid_csv());
  for (const bool with_file : {false, true}) {
    const std::string base = valid_scene(with_file ? csv : "");
    REQUIRE_NOTHROW(io::parse_scene(base, "fuzz.toml", {}));
    fuzz_in_process(with_file ? "scene with initial.file" : "scene", base, 800, [](const std::string& text) {
      const io::Scene s = io::parse_scene(text, "fuzz.toml", {});
      (void)io::resolved_scene_toml(s, 0.01);
      (void)s.trajectory_interval(0.01);
    });
  }
}

TEST_CASE("fuzz: the particle CSV reader accepts or throws SceneError, for a thousand mutated files", "[fuzz]") {
  const auto path = fuzz_dir("csv") / "particles.csv";
  const std::string scene = "[shear]\ngammadot_hat = 1e-3\n[run]\nsteps = 10\n";
  const std::vector<std::string> sets = {"initial.file=" + path.string(), "box.lengths=[10,10,10]", "box.strain=0.1"};
  fuzz_in_process("particle CSV", valid_csv(), 1000, [&](const std::string& text) {
    write_file(path, text);
    (void)io::read_particle_csv(path.string(), {10, 10, 10});
    const io::Scene s = io::parse_scene(scene, "fuzz.toml", sets);  // the format detection
    io::check_initial_particles(io::read_initial_particles(s), s);
  });
}

TEST_CASE("fuzz: the LAMMPS data reader accepts or throws SceneError, for a thousand mutated files", "[fuzz]") {
  const auto path = fuzz_dir("lammps") / "particles.data";
  const std::string scene = "[shear]\ngammadot_hat = 1e-3\n[run]\nsteps = 10\n";
  fuzz_in_process("LAMMPS data", valid_lammps(), 1000, [&](const std::string& text) {
    write_file(path, text);
    (void)io::read_lammps_data(path.string());
    const io::Scene s = io::parse_scene(scene, "fuzz.toml", {"initial.file=" + path.string()});
    io::check_initial_particles(io::read_initial_particles(s), s);
  });
}

namespace {

std::size_t lines_with(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

/// Runs the executable on `cases` mutants of `base` written to `file`, with `args` after `run`.
void fuzz_process(const std::string& what, const std::string& base, const std::filesystem::path& file,
                  const std::string& args, int cases) {
  const std::uint64_t seed = fuzz_seed();
  const auto dir = file.parent_path();
  const auto out = dir / "out";
  std::cout << "fuzz rheodem run, " << what << ": seed " << seed << ", " << cases << " cases" << std::endl;
  int ran = 0;
  for (int index = 0; index < cases; ++index) {
    if (only_case() && *only_case() != index) continue;
    // Other cases than in process, one mutation each: more of them get past the readers to a run.
    const Mutant m = mutant(base, seed, 1'000'000 + index, 1);
    write_file(file, m.text);
    std::filesystem::remove_all(out);
    const auto r = test::run_rheodem("run " + args + " --set run.steps=1 --out '" + out.string() + "'", dir);
    INFO(what << " case " << index << " of seed " << seed << " (" << m.log << ")\nstderr:\n"
              << r.err << "\ninput:\n"
              << shown(m.text));
    CHECK((r.exit_code == 0 || r.exit_code == 2));
    if (r.exit_code == 2) {
      CHECK(lines_with(r.err, "rheodem: error:") == 1);
      CHECK_FALSE(std::filesystem::exists(out));
    }
    CHECK(lines_with(r.out, "nan") == 0);
    ran += r.exit_code == 0 ? 1 : 0;
  }
  std::cout << "fuzz rheodem run, " << what << ": " << ran << " ran, " << cases - ran << " refused" << std::endl;
}

}  // namespace

TEST_CASE("fuzz: rheodem run on mutated scenes, CSVs and LAMMPS files exits 0 or 2, one message, nothing left",
          "[fuzz][process]") {
  const auto scene_dir = test::work_dir("fuzz-scene");
  fuzz_process("scene", kRunScene, scene_dir / "scene.toml", "'" + (scene_dir / "scene.toml").string() + "'", 14);

  const auto csv_dir = test::work_dir("fuzz-csv");
  write_file(csv_dir / "scene.toml",
             std::string(kRunScene).substr(std::string(kRunScene).find("[fluid]")) +
                 "[initial]\nfile = \"particles.csv\"\n[box]\nlengths = [10, 10, 10]\nstrain = 0.1\n");
  fuzz_process("particle CSV", valid_csv(), csv_dir / "particles.csv", "'" + (csv_dir / "scene.toml").string() + "'",
               14);

  const auto lammps_dir = test::work_dir("fuzz-lammps");
  write_file(lammps_dir / "scene.toml", std::string(kRunScene).substr(std::string(kRunScene).find("[fluid]")) +
                                            "[initial]\nfile = \"particles.data\"\n");
  fuzz_process("LAMMPS data", valid_lammps(), lammps_dir / "particles.data",
               "'" + (lammps_dir / "scene.toml").string() + "'", 14);
}
