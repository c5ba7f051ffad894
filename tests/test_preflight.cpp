// What a run checks before anything is written: the format of initial.file and what its particles would do at the
// first step, the random packing against the box and its cut-offs, memory, and the output directory.
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "analysis/Rheology.hpp"
#include "core/Box.hpp"
#include "core/Random.hpp"
#include "io/InitialFile.hpp"
#include "io/LammpsData.hpp"
#include "io/ParticleCsv.hpp"
#include "io/Preflight.hpp"
#include "io/Scene.hpp"

using namespace rheodem;
using Catch::Matchers::Contains;

namespace {

const char* kSheared = "[shear]\ngammadot_hat = 1e-3\n[run]\nstrain = 1\n";

std::filesystem::path temp_dir() {
  const auto dir = std::filesystem::temp_directory_path() / "rheodem-test-preflight";
  std::filesystem::create_directories(dir);
  return dir;
}

std::string write_file(const std::string& name, const std::string& body) {
  const auto path = temp_dir() / name;
  std::ofstream out(path);
  out << body;
  return path.string();
}

std::string csv_of(const std::vector<std::string>& rows) {
  std::string text = std::string(io::kParticleCsvHeader) + "\n";
  for (const auto& r : rows) text += r + "\n";
  return text;
}

io::Scene scene_with(const std::string& csv, std::vector<std::string> sets = {}) {
  sets.push_back("initial.file=" + csv);
  sets.push_back("box.lengths=[10,10,10]");
  return io::parse_scene(kSheared, "s.toml", sets);
}

const char* kLammps =
    "title\n\n2 atoms\n1 atom types\n0 10 xlo xhi\n0 10 ylo yhi\n0 10 zlo zhi\n\nAtoms # sphere\n\n"
    "1 1 1 1 2 2 2\n2 1 1 1 5 5 5\n";

}  // namespace

TEST_CASE("initial.file: the content decides the format, and a file of neither says what was tried", "[preflight]") {
  auto format_of = [](const std::string& path) { return io::detect_initial_format(path).format; };
  // Content over name: a CSV called .data, a LAMMPS file called .csv.
  CHECK(format_of(write_file("p.data", csv_of({"0,1,1,1,1,0,0,0,0,0,0"}))) == io::InitialFormat::ParticleCsv);
  CHECK(format_of(write_file("l.csv", kLammps)) == io::InitialFormat::LammpsData);
  CHECK(format_of(write_file("l.data", kLammps)) == io::InitialFormat::LammpsData);
  CHECK_THAT(io::detect_initial_format(write_file("l2.data", kLammps)).reason, Contains("'N atoms' line"));

  CHECK_THROWS_WITH(io::detect_initial_format(write_file("bad.csv", "id,d,x\n0,1,1\n")),
                    Contains("'" + (temp_dir() / "bad.csv").string() + "' was read as a particle CSV") &&
                        Contains("its name ends in .csv") && Contains("line 1, 'id,d,x', is not the header"));
  CHECK_THROWS_WITH(io::detect_initial_format(write_file("bad.txt", "# c\nid,diameter,x\n")),
                    Contains("was read as a particle CSV (its first line has commas") && Contains("line 2"));
  CHECK_THROWS_WITH(io::detect_initial_format(write_file("empty.csv", "")), Contains("is empty"));
  CHECK_THROWS_WITH(io::detect_initial_format(write_file("blank.csv", "\n  \n# only a comment\n")),
                    Contains("is empty"));
  CHECK_THROWS_WITH(io::detect_initial_format(write_file("title-only.data", "just a title\n\nAtoms\n")),
                    Contains("is neither a particle CSV") && Contains("nor a LAMMPS data file (no 'N atoms' line"));
  CHECK_THROWS_WITH(io::detect_initial_format(temp_dir().string()), Contains("is a directory"));
  CHECK_THROWS_WITH(io::detect_initial_format((temp_dir() / "missing.csv").string()), Contains("cannot be opened"));
  CHECK_THROWS_WITH(io::detect_initial_format("/dev/null"), Contains("not a regular file"));

  // In a scene the box keys follow the detected format: a wrong header is not blamed on box.lengths.
  CHECK_THROWS_WITH(
      io::parse_scene(kSheared, "s.toml", {"initial.file=" + (temp_dir() / "bad.csv").string(), "box.lengths=[5,5,5]"}),
      Contains("was read as a particle CSV") && !Contains("box.lengths"));
}

TEST_CASE("initial.file: a reader's error says which format was read and why", "[preflight]") {
  const std::string csv = write_file("short.csv", csv_of({"0,1,1,1,1,0,0,0,0,0,0", "1,1,2,2,2,0,0,0,0,0"}));
  CHECK_THROWS_WITH(io::read_initial_particles(scene_with(csv)),
                    Contains("initial.file read as a particle CSV (its first line") && Contains(":3: expected 11"));
}

TEST_CASE("initial.file: overlapping particles are named, also across a tilted periodic boundary", "[preflight]") {
  // 0 and 1 overlap by half a diameter straight; 2 and 3 only through the y faces of a cell tilted by 2.5.
  const std::string straight =
      write_file("overlap.csv", csv_of({"0,1,1,1,1,0,0,0,0,0,0", "1,1,1.5,1,1,0,0,0,0,0,0", "2,1,5,5,5,0,0,0,0,0,0"}));
  const io::Scene s = scene_with(straight, {"run.max_overlap=0.5"});
  const io::InitialParticles initial = io::read_initial_particles(s);
  const io::WorstOverlap worst = io::largest_overlap(initial, 0.5);
  CHECK(worst.fraction == Approx(1.0));  // δ = 0.5, d_ij = 0.5
  CHECK(worst.id_i + worst.id_j == 1);
  CHECK(worst.pairs_beyond == 1);
  CHECK_THROWS_WITH(io::check_initial_particles(initial, s),
                    Contains("particles 0 and 1 of initial.file") && Contains("overlap by 1 d_ij") &&
                        Contains("run.max_overlap = 0.5") && !Contains("time step"));

  io::InitialParticles tilted;
  tilted.lengths = {10, 10, 10};
  tilted.strain = 0.25;  // tilt 2.5: an image across the y faces is shifted by 2.5 in x
  tilted.particles = {
      {2, 1.0, {3.0, 0.1, 5.0}, {}, {}}, {3, 1.0, {5.7, 9.9, 5.0}, {}, {}}, {4, 1.0, {7, 5, 5}, {}, {}}};
  const io::WorstOverlap across = io::largest_overlap(tilted, 0.1);
  // Image of 3 below the bottom face: (5.7 - 2.5, 9.9 - 10) = (3.2, -0.1), sqrt(0.04 + 0.04) from particle 2.
  CHECK(across.fraction == Approx((1.0 - std::sqrt(0.08)) / 0.5));
  CHECK(across.id_i + across.id_j == 5);
  tilted.strain = 0.0;  // without the tilt they are 2.7 apart in x: no overlap
  CHECK(io::largest_overlap(tilted, 0.1).fraction == 0.0);
}

TEST_CASE("initial.file: the overlap search finds the brute-force largest overlap in a tilted cell", "[preflight]") {
  core::Random rng(7);
  for (const double strain : {0.0, 0.3, -0.44}) {  // |strain Ly| <= Lx / 2 = 4
    io::InitialParticles initial;
    initial.lengths = {8, 9, 10};
    initial.strain = strain;
    const core::Box box(initial.lengths, 0.0, strain);
    for (std::int64_t id = 0; id < 150; ++id) {
      const core::Vec3 s{rng.uniform(), rng.uniform(), rng.uniform()};
      initial.particles.push_back({id, rng.uniform() < 0.3 ? 1.4 : 1.0, box.from_fractional(s), {}, {}});
    }
    double expect = 0.0;  // over the images -1 … 1 on each axis (enough: every edge exceeds two diameters)
    for (std::size_t i = 0; i < initial.particles.size(); ++i)
      for (std::size_t j = i + 1; j < initial.particles.size(); ++j)
        for (int a = -1; a <= 1; ++a)
          for (int b = -1; b <= 1; ++b)
            for (int c = -1; c <= 1; ++c) {
              const auto& p = initial.particles[i];
              const auto& q = initial.particles[j];
              const core::Vec3 d = q.position + box.image_shift({a, b, c}) - p.position;
              const double sum = p.diameter + q.diameter;
              expect = std::max(expect, (0.5 * sum - norm(d)) * sum / (p.diameter * q.diameter));
            }
    INFO("strain " << strain);
    REQUIRE(expect > 0.0);
    CHECK(io::largest_overlap(initial, 1.0).fraction == Approx(expect).epsilon(1e-12));
  }
}

TEST_CASE("initial.file: a velocity that outruns the neighbour list at the first step is named", "[preflight]") {
  const std::string fast =
      write_file("fast.csv", csv_of({"0,1,1,1,1,0,0,0,0,0,0", "7,1,5,5,5,1e6,0,0,0,0,0", "2,1,8,8,8,0,0,0,0,0,0"}));
  const io::Scene s = scene_with(fast);
  CHECK_THROWS_WITH(io::check_initial_particles(io::read_initial_particles(s), s),
                    Contains("particle 7 of initial.file") && Contains("velocity (1e+06, 0, 0)") &&
                        Contains("more than run.skin = 0.1"));
  // The streaming flow itself is no reason: v = u(y) moves nothing relative to the affine motion.
  const std::string streaming =
      write_file("streaming.csv", csv_of({"0,1,1,1,1,-0.004,0,0,0,0,0", "1,1,5,9,5,0.004,0,0,0,0,0"}));
  const io::Scene t = scene_with(streaming, {"shear.gammadot_hat=1e-3"});
  CHECK_NOTHROW(io::check_initial_particles(io::read_initial_particles(t), t));
}

TEST_CASE("initial.file: particles.count and packing.phi given with the file must agree with it", "[preflight]") {
  const std::string csv =
      write_file("three.csv", csv_of({"0,1,1,1,1,0,0,0,0,0,0", "1,1,3,3,3,0,0,0,0,0,0", "2,1,6,6,6,0,0,0,0,0,0"}));
  const io::Scene wrong = scene_with(csv, {"particles.count=2000"});
  CHECK_THROWS_WITH(io::check_initial_particles(io::read_initial_particles(wrong), wrong),
                    Contains("particles.count = 2000 is given with initial.file") && Contains("holds 3 particles"));
  const io::Scene right = scene_with(csv, {"particles.count=3"});
  CHECK_NOTHROW(io::check_initial_particles(io::read_initial_particles(right), right));
  const io::Scene phi = scene_with(csv, {"packing.phi=0.5"});
  CHECK_THROWS_WITH(io::check_initial_particles(io::read_initial_particles(phi), phi),
                    Contains("packing.phi = 0.5 is given with initial.file") && Contains("fill phi = 0.00157"));
}

TEST_CASE("a LAMMPS file with a huge tilt is reduced at once, not one ulp at a time", "[preflight][lammps]") {
  const std::string path =
      write_file("tilt.data",
                 "t\n\n2 atoms\n0 3 xlo xhi\n0 5 ylo yhi\n0 5 zlo zhi\n1e20 0 0 xy xz yz\n\nAtoms\n\n"
                 "1 1 1 1 0 1 1\n2 1 1 1 1 3 3\n");
  const auto start = std::chrono::steady_clock::now();
  try {
    const io::LammpsData d = io::read_lammps_data(path);
    CHECK(std::abs(d.strain * 5.0) <= 1.5);
  } catch (const io::SceneError&) {  // positions of a tilt that large lie outside the box: refused is fine too
  }
  CHECK(std::chrono::steady_clock::now() - start < std::chrono::seconds(1));
}

TEST_CASE("a random packing too small for its cut-offs says the smallest count that fits", "[preflight]") {
  const io::Scene two = io::parse_scene(kSheared, "s.toml", {"particles.count=2", "fluid.eta_hat=1e-3"});
  const std::string problem = io::packing_size_problem(two);
  CHECK_THAT(problem, Contains("particles.count = 2 is too small for the box and its cut-offs") &&
                          Contains("the smallest particles.count that fits is"));
  const auto at = problem.find("fits is ") + 8;
  const std::size_t smallest = std::stoul(problem.substr(at));
  CHECK(io::packing_size_problem(
            io::parse_scene(kSheared, "s.toml", {"particles.count=" + std::to_string(smallest), "fluid.eta_hat=1e-3"}))
            .empty());
  CHECK_FALSE(io::packing_size_problem(
                  io::parse_scene(kSheared, "s.toml",
                                  {"particles.count=" + std::to_string(smallest - 1), "fluid.eta_hat=1e-3"}))
                  .empty());
  CHECK(io::packing_size_problem(io::parse_scene(kSheared, "s.toml", {})).empty());  // 2000 spheres
  CHECK_THAT(io::packing_size_problem(io::parse_scene(kSheared, "s.toml", {"box.lengths=[0.001, 0.001, 10000]"})),
             Contains("no particles.count up to 1e8 fits this box.lengths shape"));
}

TEST_CASE("above jamming the random packing warns with the overlaps measured there", "[preflight]") {
  CHECK(io::packing_overlap_warning(io::parse_scene(kSheared, "s.toml", {"packing.phi=0.6"})).empty());
  CHECK_THAT(io::packing_overlap_warning(io::parse_scene(kSheared, "s.toml", {"packing.phi=0.7"})),
             Contains("above the jamming density") && Contains("0.14 - 0.2 d_ij"));
}

TEST_CASE("memory: the estimate grows with N and is compared with what the process may use", "[preflight]") {
  const io::Scene s = io::parse_scene(kSheared, "s.toml", {});
  const auto one = io::estimated_bytes_per_process(1'000'000, s, 1);
  CHECK(one > 1'000'000u * 1150u);  // at least the 1.15 kB per sphere measured on one rank
  CHECK(io::estimated_bytes_per_process(2'000'000, s, 1) == Approx(2.0 * static_cast<double>(one)).epsilon(1e-6));
  CHECK(io::estimated_bytes_per_process(1'000'000, s, 4) < one);
  const io::MemoryBudget small{1'000'000'000, "a test budget"};
  CHECK_THAT(io::memory_problem(10'000'000, s, 1, small), Contains("10000000 particles need about") && Contains("GB") &&
                                                              Contains("more than the 1 GB available") &&
                                                              Contains("a test budget"));
  CHECK(io::memory_problem(1000, s, 1, small).empty());
  const auto budget = io::memory_budget(1);
  REQUIRE(budget);
  CHECK(budget->bytes > 100'000'000u);
  CHECK(io::format_bytes(1.72e12) == "1.72 TB");
  // The largest count TOML holds: the estimate saturates instead of overflowing its conversion.
  CHECK(io::estimated_bytes_per_process(9'223'372'036'854'775'807ull, s, 1) == 10'000'000'000'000'000'000ull);
  CHECK_THROWS_WITH(io::parse_scene(kSheared, "s.toml", {"particles.count=9223372036854775807"}),
                    Contains("must be an integer in [2, 1e8]"));
}

TEST_CASE("the output directory: a path under a regular file, a regular file, and a good one", "[preflight]") {
  const std::string file = write_file("not-a-dir", "x");
  CHECK_THAT(io::output_directory_problem(file + "/out"),
             Contains("output directory '" + file + "/out' (--out) cannot be created") &&
                 Contains("is a regular file, not a directory"));
  CHECK_THAT(io::output_directory_problem(file), Contains("is a regular file, not a directory"));
  CHECK(io::output_directory_problem(temp_dir().string()).empty());
  const auto fresh = temp_dir() / "a" / "b" / "c";
  std::filesystem::remove_all(temp_dir() / "a");
  CHECK(io::output_directory_problem(fresh.string()).empty());
  CHECK_FALSE(std::filesystem::exists(temp_dir() / "a"));  // checked, not created
  CHECK(io::output_directory_problem("").empty());         // the working directory
}

TEST_CASE("I_I at a mean pressure below zero is absent, and an unbounded error is inf, never NaN", "[analysis]") {
  std::vector<core::StressSample> samples(64);
  for (std::size_t k = 0; k < samples.size(); ++k) {
    auto& s = samples[k];
    s.step = static_cast<std::int64_t>(k + 1);
    s.strain = 0.01 * static_cast<double>(k + 1);
    s.contact(0, 1) = s.contact(1, 0) = 1.0;
    // P = -tr/3: all negative here.
    for (int a = 0; a < 3; ++a) s.contact(a, a) = 1.0 + 0.1 * static_cast<double>(k % 3);
  }
  const auto negative = analysis::steady_state(samples, 1e-3, 1e-3, 100, 0.0, 0);
  CHECK_FALSE(negative.i_i);
  REQUIRE(negative.mu);
  CHECK(std::isfinite(negative.mu->error));
  // A mean P > 0 with blocks of P < 0: the mean stands, its error has no bound.
  for (std::size_t k = 0; k < samples.size(); ++k)
    for (int a = 0; a < 3; ++a) samples[k].contact(a, a) = k < 8 ? 5.0 : -2.0;
  const auto mixed = analysis::steady_state(samples, 1e-3, 1e-3, 100, 0.0, 0);
  REQUIRE(mixed.i_i);
  CHECK(std::isfinite(mixed.i_i->mean));
  CHECK(std::isinf(mixed.i_i->error));
}
