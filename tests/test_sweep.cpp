// Sweep files: coupling expressions, expansion into runs (names, ranges, couplings, seeds, scenes the scene parser
// reads back), and the errors of bad sweep files, each before anything is written.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "io/Expression.hpp"
#include "io/Scene.hpp"
#include "io/Sweep.hpp"

using namespace rheodem;
using Catch::Matchers::Contains;

namespace {

namespace fs = std::filesystem;

const char* kBase =
    "[particles]\ncount = 100\n[packing]\nphi = 0.5\n[fluid]\neta_hat = 2e-3\n[shear]\ngammadot_hat = 1e-3\n"
    "[run]\nstrain = 0.1\n";

/// A scratch directory with base.toml and sweep.toml; returns the sweep file's path.
std::string write_sweep(const std::string& name, const std::string& sweep, const std::string& base = kBase) {
  const fs::path dir = fs::temp_directory_path() / ("rheodem-test-sweep-" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "base.toml") << base;
  std::ofstream(dir / "sweep.toml") << sweep;
  return (dir / "sweep.toml").string();
}

std::vector<io::SweepRun> expand(const std::string& name, const std::string& sweep) {
  return io::expand_sweep(io::parse_sweep(write_sweep(name, sweep)));
}

double eval(const std::string& text, double x = 0.0) {
  return io::Expression::parse(text).evaluate([&](const std::string& n) {
    if (n == "x" || n == "a.b") return x;
    throw std::runtime_error("unknown " + n);
  });
}

}  // namespace

TEST_CASE("coupling expressions: precedence, functions, dotted names, errors with the position", "[sweep]") {
  CHECK(eval("1 + 2 * 3") == 7.0);
  CHECK(eval("(1 + 2) * 3") == 9.0);
  CHECK(eval("2 ^ 3 ^ 2") == 512.0);  // right-associative
  CHECK(eval("-2 ^ 2") == -4.0);      // ^ binds tighter than unary minus
  CHECK(eval("10 / 4 - 1") == 1.5);
  CHECK(eval("sqrt(x) * a.b", 4.0) == 8.0);
  CHECK(eval("pow(x, 0.5) + max(1, x) + min(1, x) + log10(1e3) + round(2.6)", 4.0) == Approx(2 + 4 + 1 + 3 + 3));
  CHECK(eval("exp(log(x))", 3.0) == Approx(3.0));
  CHECK(io::Expression::parse("St * fluid.eta_hat / St").names() == std::vector<std::string>{"St", "fluid.eta_hat"});
  CHECK_THROWS_WITH(io::Expression::parse("1 +"), Contains("position 4"));
  CHECK_THROWS_WITH(io::Expression::parse("2 * (x"), Contains("expected ')'"));
  CHECK_THROWS_WITH(io::Expression::parse("foo(1)"), Contains("unknown function 'foo'"));
  CHECK_THROWS_WITH(io::Expression::parse("pow(1)"), Contains("pow takes 2 argument(s), not 1"));
  CHECK_THROWS_WITH(io::Expression::parse("x $ 2"), Contains("unexpected '$'"));
}

TEST_CASE("a sweep expands into every combination, the first axis slowest and the seeds fastest", "[sweep]") {
  const auto runs = expand("product",
                           "base = \"base.toml\"\nrealisations = 2\n[set]\nrun.strain = 0.2\n[axes]\n"
                           "packing.phi = [0.50, 0.55]\n"
                           "shear.gammadot_hat = { from = 1e-4, to = 1e-2, points = 3, scale = \"log\" }\n");
  REQUIRE(runs.size() == 12);
  CHECK(runs[0].name == "phi=0.5_gammadot_hat=1e-04_seed=1");
  CHECK(runs[1].name == "phi=0.5_gammadot_hat=1e-04_seed=2");
  CHECK(runs[2].name == "phi=0.5_gammadot_hat=0.001_seed=1");  // 10^(log10(1e-4) + 1): exactly 1e-3, tidied
  CHECK(runs[11].name == "phi=0.55_gammadot_hat=0.01_seed=2");
  CHECK(runs[11].point == 5);
  CHECK(runs[11].point_name == "phi=0.55_gammadot_hat=0.01");
  for (std::size_t i = 0; i < runs.size(); ++i) {
    CHECK(runs[i].task == i);
    CHECK(runs[i].point == i / 2);
    const io::Scene scene = io::parse_scene(runs[i].scene_text, "readback", {});
    CHECK(scene.seed == static_cast<std::uint64_t>(i % 2 + 1));
    CHECK(*scene.strain == 0.2);
    CHECK(scene.count == 100);  // from the base scene
    CHECK(runs[i].scene_hash == io::scene_hash(runs[i].scene_text));
  }
  CHECK(io::parse_scene(runs[2].scene_text, "r", {}).gammadot_hat == 1e-3);
  CHECK(io::parse_scene(runs[6].scene_text, "r", {}).phi == 0.55);
  // Expanding twice gives the same scenes: the hashes are what resuming compares.
  const auto again = expand("product-again",
                            "base = \"base.toml\"\nrealisations = 2\n[set]\nrun.strain = 0.2\n[axes]\n"
                            "packing.phi = [0.50, 0.55]\n"
                            "shear.gammadot_hat = { from = 1e-4, to = 1e-2, points = 3, scale = \"log\" }\n");
  CHECK(again[7].scene_hash == runs[7].scene_hash);
}

TEST_CASE("couplings follow other keys: a sweep at fixed Stokes number, chained couplings", "[sweep]") {
  const auto runs = expand("coupling",
                           "base = \"base.toml\"\n[axes]\nfluid.eta_hat = [1e-3, 4e-3]\nSt = [0.5, 2]\n"
                           "[couplings]\nrun.strain = \"2 * shear.gammadot_hat / shear.gammadot_hat\"\n"
                           "shear.gammadot_hat = \"St * fluid.eta_hat\"\n");
  REQUIRE(runs.size() == 4);
  CHECK(runs[0].name == "eta_hat=0.001_St=0.5");
  for (const auto& r : runs) {
    const io::Scene s = io::parse_scene(r.scene_text, "r", {});
    const double st = r.coordinates[1].second.number.value();
    CHECK(s.gammadot_hat == Approx(st * s.eta_hat).epsilon(1e-12));
    CHECK(*s.strain == 2.0);  // read a coupling evaluated after it in the file
  }
  CHECK(io::parse_scene(runs[3].scene_text, "r", {}).gammadot_hat == 8e-3);
}

TEST_CASE("relative initial.file names are made absolute, linear ranges, explicit seeds", "[sweep]") {
  const std::string path = write_sweep("files",
                                       "base = \"base.toml\"\nseeds = [7, 9]\n[axes]\n"
                                       "run.strain = { from = 0.1, to = 0.3, points = 3 }\n");
  const auto runs = io::expand_sweep(io::parse_sweep(path));
  REQUIRE(runs.size() == 6);
  CHECK(runs[2].name == "strain=0.2_seed=7");
  CHECK(io::parse_scene(runs[5].scene_text, "r", {}).seed == 9);
  // A relative initial.file of the sweep is relative to the sweep file, wherever the run's scene is written.
  const std::string other =
      write_sweep("files2", "base = \"base.toml\"\n[set]\ninitial.file = \"state.csv\"\nbox.lengths = [5, 5, 5]\n");
  const fs::path state = fs::path(other).parent_path() / "state.csv";
  std::ofstream(state) << "id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n0,1,1,1,1,0,0,0,0,0,0\n1,1,3,3,3,0,0,0,0,0,0\n";
  const auto with_file = io::expand_sweep(io::parse_sweep(other));
  REQUIRE(with_file.size() == 1);
  CHECK(with_file[0].name == "base");
  CHECK(io::parse_scene(with_file[0].scene_text, "r", {}).initial_file == state.string());
}

TEST_CASE("bad sweep files stop with one message naming the problem", "[sweep]") {
  struct Case {
    std::string sweep, expect;
  };
  const std::vector<Case> cases = {
      {"base = \"base.toml\"\n[axes]\npacking.phii = [0.5]\n", "unknown scene key 'packing.phii'"},
      {"base = \"base.toml\"\n[set]\nfluid.viscosity = 1\n", "unknown scene key 'fluid.viscosity'"},
      {"base = \"base.toml\"\n[axes]\npacking.phi = []\n", "the axis has no values"},
      {"base = \"base.toml\"\n[axes]\nshear.gammadot_hat = { from = 0, to = 1e-2, points = 3, scale = \"log\" }\n",
       "a log range needs positive ends"},
      {"base = \"base.toml\"\n[axes]\nrun.strain = { from = 1, to = 2, points = 0 }\n", "points >= 1"},
      {"base = \"base.toml\"\n[axes]\nrun.strain = { from = 1, to = 2, points = -3 }\n", "points >= 1"},
      {"base = \"base.toml\"\n[couplings]\nshear.gammadot_hat = \"2 * run.strain\"\nrun.strain = \"fluid.eta_hat + "
       "shear.gammadot_hat\"\n",
       "[couplings] form a loop: shear.gammadot_hat -> run.strain -> shear.gammadot_hat"},
      {"base = \"base.toml\"\n[couplings]\nrun.strain = \"2 * run.strain\"\n", "form a loop: run.strain -> run.strain"},
      {"base = \"base.toml\"\n[couplings]\nrun.strain = \"2 * Re\"\n", "Re is not an axis, a coupling"},
      {"base = \"base.toml\"\n[axes]\nSt = [1, 2]\n", "'St' is neither a scene key"},
      {"base = \"base.toml\"\n[axes]\npacking.phi = [0.5, 0.5]\n", "the value 0.5 appears twice"},
      {"base = \"base.toml\"\n[axes]\npacking.phi = [0.5]\n[set]\npacking.phi = 0.5\n", "given both as an axis"},
      {"base = \"base.toml\"\n[axes]\npacking.phi = [0.5, 0.8]\n", "packing.phi must lie in (0, 0.74)"},
      {"base = \"base.toml\"\nrealisation = 2\n", "unknown entry 'realisation'"},
      {"base = \"missing.toml\"\n", "cannot be opened"},
      {"[axes]\npacking.phi = [0.5]\n", "base = \"SCENE.toml\""},
      {"base = \"base.toml\"\n[couplings]\nrun.strain = \"2 *\"\n", "expression \"2 *\""},
      {"base = \"base.toml\"\n[axes]\npacking.phi = 0.5\n", "an axis is a list"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    INFO(cases[i].sweep);
    const std::string path = write_sweep("bad" + std::to_string(i), cases[i].sweep);
    CHECK_THROWS_AS(io::expand_sweep(io::parse_sweep(path)), io::SceneError);
    CHECK_THROWS_WITH(io::expand_sweep(io::parse_sweep(path)), Contains(cases[i].expect));
  }
}
