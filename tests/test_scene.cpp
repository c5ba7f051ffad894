// Scene parsing: every key checked, with errors that name the key and the allowed range.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "io/ParticleCsv.hpp"
#include "io/Scene.hpp"

using namespace rheodem;
using Catch::Matchers::Contains;

namespace {
const char* kBase =
    "[packing]\nphi = 0.5\n[fluid]\neta_hat = 2.15e-3\n[shear]\ngammadot_hat = 1e-3\n[run]\nstrain = 2\n";
io::Scene parse(const std::string& text, std::vector<std::string> overrides = {}) {
  return io::parse_scene(text, "test.toml", overrides);
}
}  // namespace

TEST_CASE("a valid scene is parsed into its parameters", "[scene]") {
  const io::Scene s = parse(kBase);
  CHECK(s.phi == 0.5);
  CHECK(s.eta_hat == 2.15e-3);
  CHECK(s.gammadot_hat == 1e-3);
  CHECK(*s.strain == 2.0);
  CHECK(s.count == 2000);
  const auto p = s.simulation_params(1.0);
  CHECK(p.lubrication.eta == 2.15e-3);
  CHECK(p.contact.kt == Approx(2.0 / 7.0));
  CHECK(p.dt > 0.0);
}

TEST_CASE("command-line overrides replace any key, in TOML syntax or as a bare string", "[scene]") {
  const io::Scene s = parse(kBase, {"packing.phi=0.6", "particles.count=500", "fluid.tangential=false",
                                    "box.lengths=[10, 12, 14]", "run.dt=0.01"});
  CHECK(s.phi == 0.6);
  CHECK(s.count == 500);
  CHECK_FALSE(s.tangential_lubrication);
  CHECK(s.box_lengths->y == 12.0);
  CHECK(*s.dt == 0.01);
  CHECK_THAT(s.text, Contains("--set packing.phi=0.6"));
}

TEST_CASE("unknown keys are errors that name the key and list the known ones", "[scene]") {
  CHECK_THROWS_WITH(parse(std::string(kBase) + "[fluid]\nviscosity = 1\n"), Contains("not valid TOML"));
  CHECK_THROWS_WITH(parse(kBase, {"fluid.viscosity=1"}),
                    Contains("unknown key 'fluid.viscosity'") && Contains("fluid.eta_hat"));
  CHECK_THROWS_WITH(parse(std::string(kBase) + "[solver]\nx = 1\n"), Contains("unknown key 'solver.x'"));
  CHECK_THROWS_WITH(parse("phi = 0.5\n[run]\nsteps = 1\n"), Contains("'phi' is not a section"));
}

TEST_CASE("wrong types and impossible values name the key and the allowed range", "[scene]") {
  CHECK_THROWS_WITH(parse(kBase, {"packing.phi=0.74"}), Contains("packing.phi") && Contains("(0, 0.74)"));
  CHECK_THROWS_WITH(parse(kBase, {"packing.phi=0"}), Contains("packing.phi"));
  CHECK_THROWS_WITH(parse(kBase, {"fluid.eta_hat=-1e-3"}), Contains("fluid.eta_hat") && Contains("[0, 100]"));
  CHECK_THROWS_WITH(parse(kBase, {"particles.count=1"}), Contains("particles.count") && Contains("[2, 1e8]"));
  CHECK_THROWS_WITH(parse(kBase, {"particles.count=2.5"}), Contains("particles.count must be an integer"));
  CHECK_THROWS_WITH(parse(kBase, {"packing.phi=dense"}), Contains("packing.phi must be a number"));
  CHECK_THROWS_WITH(parse(kBase, {"box.lengths=[1, 2]"}), Contains("box.lengths must be an array of 3 numbers"));
  CHECK_THROWS_WITH(parse(kBase, {"run.discard_strain=3"}), Contains("run.discard_strain"));
  CHECK_THROWS_WITH(parse(kBase, {"run.steps=10"}), Contains("not both"));
  CHECK_THROWS_WITH(parse(kBase, {"fluid.h_inner=0.1"}), Contains("fluid.h_inner"));
  CHECK_THROWS_WITH(parse(kBase, {"noequals"}), Contains("expected section.key=value"));
  CHECK_THROWS_WITH(parse("[shear]\ngammadot_hat = 0\n[run]\nstrain = 1\n"), Contains("run.steps"));
}

TEST_CASE("a missing initial file or scene file is a clear error", "[scene]") {
  CHECK_THROWS_WITH(parse(kBase, {"initial.file=/nonexistent/p.csv", "box.lengths=[5,5,5]"}),
                    Contains("/nonexistent/p.csv") && Contains("cannot be opened"));
  // A CSV needs box.lengths (test_lammps_data.cpp: a LAMMPS data file brings its own box); an unreadable file is
  // reported first, since its format decides.
  CHECK_THROWS_WITH(parse(kBase, {"initial.file=x.csv"}), Contains("'x.csv' cannot be opened"));
  CHECK_THROWS_WITH(io::load_scene("/nonexistent/scene.toml", {}), Contains("cannot be opened"));
}

TEST_CASE("particle CSV errors name the file and line", "[scene][csv]") {
  const auto path = (std::filesystem::temp_directory_path() / "rheodem-test-bad.csv").string();
  auto write = [&](const std::string& body) {
    std::ofstream out(path);
    out << body;
  };
  const std::string header = std::string(io::kParticleCsvHeader) + "\n";
  const core::Vec3 box{5, 5, 5};
  write("id,d,x\n");
  CHECK_THROWS_WITH(io::read_particle_csv(path, box), Contains(":1: expected the header"));
  write(header + "0,1,1,1,1,0,0,0,0,0,0\n1,1,2,2,2,0,0,0,0,0\n");
  CHECK_THROWS_WITH(io::read_particle_csv(path, box), Contains(":3: expected 11"));
  write(header + "0,1,1,1,1,0,0,0,0,0,0\n0,1,2,2,2,0,0,0,0,0,0\n");
  CHECK_THROWS_WITH(io::read_particle_csv(path, box), Contains("duplicate id 0"));
  write(header + "0,1,1,1,1,0,0,0,0,0,0\n1,-1,2,2,2,0,0,0,0,0,0\n");
  CHECK_THROWS_WITH(io::read_particle_csv(path, box), Contains("diameter must be > 0"));
  write(header + "0,1,1,1,1,0,0,0,0,0,0\n1,1,2,7,2,0,0,0,0,0,0\n");
  CHECK_THROWS_WITH(io::read_particle_csv(path, box), Contains("position y = 7 lies outside the box"));
  write(header + "0,1,1,1,1,0,0,0,0,0,0\n1,1,2,2,abc,0,0,0,0,0,0\n");
  CHECK_THROWS_WITH(io::read_particle_csv(path, box), Contains("column 5"));
  // A written state reads back bit for bit.
  std::vector<core::ParticleState> ps = {{3, 1.4, {0.1, 1.0 / 3.0, 4.9}, {1e-7, -2.5, 0}, {0, 0, std::acos(-1.0)}},
                                         {1, 1.0, {2, 2, 2}, {}, {}}};
  io::write_particle_csv(path, ps, {"a comment"});
  const auto back = io::read_particle_csv(path, box);
  REQUIRE(back.size() == 2);
  CHECK(back[0].id == 1);
  CHECK(back[1].position.y == ps[0].position.y);
  CHECK(back[1].omega.z == ps[0].omega.z);
  CHECK(back[1].velocity.x == ps[0].velocity.x);
  CHECK_FALSE(std::filesystem::exists(path + ".tmp"));
}

TEST_CASE("rheodem keys lists every key with its default", "[scene]") {
  const std::string keys = io::describe_keys();
  for (const char* key : {"particles.count", "packing.phi", "fluid.eta_hat", "shear.gammadot_hat", "run.strain",
                          "run.dt", "initial.file", "box.lengths", "parallel.deterministic", "parallel.decomposition"})
    CHECK_THAT(keys, Contains(key));
  CHECK_THAT(keys, Contains("\"cartesian\""));
}

TEST_CASE("the resolved scene names every key and reads back to the same scene", "[scene]") {
  const io::Scene s = io::parse_scene(
      "[particles]\ncount = 500\n[fluid]\neta_hat = 1e-3\nh_outer = 0.04\n[shear]\ngammadot_hat = 1e-3\n"
      "[run]\nstrain = 2.0\ndiscard_strain = 0.5\nsample_every = 20\n[parallel]\ndecomposition = \"metis\"\n"
      "[output]\ntrajectory_strain = 0.1\nobservables_every = 40\npairs_every = 200\ncheckpoint_every = 1000\n"
      "checkpoint_seconds = 60\n",
      "scene.toml", {});
  const double dt = 0.0123456789012345;
  const std::string text = io::resolved_scene_toml(s, dt);
  // Every key the table knows, except those that do not apply to this scene, is written out.
  for (const char* key : {"count",
                          "seed",
                          "size_ratio",
                          "phi",
                          "strain",
                          "mu_p",
                          "kt_over_kn",
                          "eta_hat",
                          "tangential",
                          "surface_velocity",
                          "h_inner",
                          "h_outer",
                          "gammadot_hat",
                          "discard_strain",
                          "dt",
                          "skin",
                          "sample_every",
                          "max_overlap",
                          "progress_seconds",
                          "deterministic",
                          "decomposition",
                          "rebalance_every",
                          "rebalance_threshold",
                          "trajectory_every",
                          "observables_every",
                          "pairs_every",
                          "checkpoint_every",
                          "checkpoint_seconds"}) {
    INFO(key);
    CHECK(text.find(std::string("\n") + key + " = ") != std::string::npos);
  }
  const io::Scene back = io::parse_scene(text, "resolved", {});
  CHECK(back.count == 500);
  CHECK(back.eta_hat == s.eta_hat);
  CHECK(back.h_outer == s.h_outer);
  CHECK(*back.strain == *s.strain);
  CHECK(back.discard_strain == s.discard_strain);
  CHECK(*back.dt == dt);  // 17 digits: exact
  CHECK(back.decomposition == "metis");
  CHECK(back.pairs_every == 200);
  CHECK(back.checkpoint_every == 1000);
  CHECK(back.checkpoint_seconds == 60.0);
  // trajectory_strain 0.1 at gammadot 1e-3 and this dt: round(0.1 / (1e-3 dt)) steps, written as an explicit count
  CHECK(s.trajectory_interval(dt) == std::llround(0.1 / (1e-3 * dt)));
  CHECK(back.trajectory_interval(dt) == s.trajectory_interval(dt));
  CHECK(back.observables_interval() == 40);
}

TEST_CASE("output cadences are checked", "[scene]") {
  const std::string base = "[shear]\ngammadot_hat = 1e-3\n[run]\nstrain = 1.0\nsample_every = 20\n";
  CHECK_THROWS_WITH(io::parse_scene(base + "[output]\nobservables_every = 30\n", "s.toml", {}),
                    Catch::Contains("output.observables_every (30) must be a multiple of run.sample_every (20)"));
  CHECK_THROWS_WITH(io::parse_scene(base + "[output]\ntrajectory_every = -1\n", "s.toml", {}),
                    Catch::Contains("output.trajectory_every must be >= 0"));
  CHECK_THROWS_WITH(io::parse_scene(base + "[output]\ntrajectory_strain = 0\n", "s.toml", {}),
                    Catch::Contains("output.trajectory_strain must be > 0"));
  CHECK(io::parse_scene(base + "[output]\ntrajectory_every = 0\n", "s.toml", {}).trajectory_interval(0.01) == 0);
  CHECK(io::parse_scene("[run]\nsteps = 10\n", "s.toml", {}).trajectory_interval(0.01) == 1000);
}

namespace {
/// Every key `rheodem keys` lists (its first column).
std::vector<std::string> all_keys() {
  std::vector<std::string> keys;
  std::istringstream lines(io::describe_keys());
  for (std::string line; std::getline(lines, line);) keys.push_back(line.substr(0, line.find(' ')));
  return keys;
}
}  // namespace

TEST_CASE("every key refuses non-finite and huge values, naming the key and what is allowed", "[scene]") {
  const std::vector<std::string> keys = all_keys();
  REQUIRE(keys.size() > 30);
  for (const auto& key : keys) {
    for (const char* value : {"nan", "inf", "-inf", "1e300", "-1e300"}) {
      INFO(key << " = " << value);
      CHECK_THROWS_AS(parse(kBase, {key + "=" + value}), io::SceneError);
      CHECK_THROWS_WITH(parse(kBase, {key + "=" + value}), Contains(key + " must"));
    }
  }
  // Integer keys: beyond their ranges (a count of steps is at most 1e13, as many as a run may have).
  for (const char* key : {"run.steps", "run.sample_every", "output.trajectory_every", "output.observables_every",
                          "output.pairs_every", "output.checkpoint_every", "run.discard_steps"}) {
    INFO(key);
    CHECK_THROWS_WITH(parse(kBase, {std::string(key) + "=20000000000000"}), Contains(key) && Contains("1e13"));
  }
  CHECK_THROWS_WITH(parse(kBase, {"parallel.rebalance_every=3000000000"}), Contains("[1, 1e6]"));
  CHECK_THROWS_WITH(parse(kBase, {"output.trajectory_strain=inf"}),
                    Contains("output.trajectory_strain must be > 0") && Contains("(0, 1e6]"));
  CHECK_THROWS_WITH(parse(kBase, {"run.progress_seconds=inf"}), Contains("[0, 1e9]"));
  CHECK_THROWS_WITH(parse(kBase, {"box.lengths=[10, inf, 10]"}),
                    Contains("box.lengths must be three numbers in (0, 1e4]"));
  CHECK_THROWS_WITH(parse(kBase, {"contact.mu_p=1e6"}), Contains("contact.mu_p must lie in [0, 100]"));
}

TEST_CASE("a trajectory interval from a huge strain per frame is the first frame only, never every step", "[scene]") {
  // 1e6 / (1e-3 * 1e-12) steps is beyond int64: llround of it was undefined and gave 1.
  const io::Scene s = parse(kBase, {"output.trajectory_strain=1e6"});
  CHECK(s.trajectory_interval(1e-12) == io::kMaxSteps);
  CHECK(s.trajectory_interval(0.01) == std::llround(1e6 / (1e-3 * 0.01)));
}

TEST_CASE("particles.count above 1e8 is refused with the memory it would need", "[scene]") {
  CHECK_THROWS_WITH(parse(kBase, {"particles.count=1000000000"}),
                    Contains("particles.count = 1000000000 must be an integer in [2, 1e8]") &&
                        Contains("TB of memory") && Contains("kB per sphere"));
  CHECK(parse(kBase, {"particles.count=100000000"}).count == 100000000);
}

TEST_CASE("the same --set key twice is an error naming the key", "[scene]") {
  CHECK_THROWS_WITH(
      parse(kBase, {"packing.phi=0.5", "run.strain=1", "packing.phi=0.6"}),
      Contains("--set packing.phi is given twice") && Contains("'packing.phi=0.5' and 'packing.phi=0.6'"));
  // The scene file and one --set: the override wins, as documented.
  CHECK(parse(kBase, {"packing.phi=0.6"}).phi == 0.6);
}

TEST_CASE("an unknown section is an error even when it is empty", "[scene]") {
  CHECK_THROWS_WITH(parse(std::string(kBase) + "[solver]\n"),
                    Contains("unknown section [solver]") && Contains("known sections: particles, packing"));
  CHECK_THROWS_WITH(parse(std::string(kBase) + "[solver]\nx = 1\n"), Contains("unknown key 'solver.x'"));
  CHECK_NOTHROW(parse(std::string(kBase) + "[contact]\n"));  // a known section may be empty
}

TEST_CASE("a directory is neither a scene nor an initial file", "[scene]") {
  const auto dir = std::filesystem::temp_directory_path() / "rheodem-test-scene-dir";
  std::filesystem::create_directories(dir);
  CHECK_THROWS_WITH(io::load_scene(dir.string(), {"run.steps=1"}), Contains("is a directory, not a scene"));
  CHECK_THROWS_WITH(parse(kBase, {"initial.file=" + dir.string(), "box.lengths=[5,5,5]"}),
                    Contains("initial.file '" + dir.string() + "' is a directory, not a particle CSV or LAMMPS"));
}

TEST_CASE("the keys of the random packing are not silently ignored with an initial file", "[scene]") {
  const auto path = (std::filesystem::temp_directory_path() / "rheodem-test-with-file.csv").string();
  {
    std::ofstream out(path);
    out << io::kParticleCsvHeader << "\n0,1,1,1,1,0,0,0,0,0,0\n1,1,3,3,3,0,0,0,0,0,0\n";
  }
  const std::string file = "initial.file=" + path, box = "box.lengths=[5,5,5]";
  CHECK_THROWS_WITH(parse(kBase, {file, box, "particles.seed=3"}),
                    Contains("particles.seed is given with initial.file") && Contains("would be ignored"));
  CHECK_THROWS_WITH(parse(kBase, {file, box, "particles.size_ratio=2"}), Contains("particles.size_ratio is given"));
  const std::string in_file = "[particles]\nseed = 4\n[initial]\nfile = \"" + path + "\"\n";
  CHECK_THROWS_WITH(parse(std::string(kBase) + in_file, {box}), Contains("particles.seed is given with initial.file"));
  // A scene's packing keys are replaced as a whole by an initial.file on the command line.
  const io::Scene replaced = parse(std::string(kBase) + "[particles]\ncount = 2000\nseed = 4\n", {file, box});
  CHECK_FALSE(replaced.count_must_match_file);
  CHECK_FALSE(replaced.phi_must_match_file);  // packing.phi of kBase: from the scene file
  // count and phi given where they would override the file must agree with it (checked when it is read).
  const io::Scene asserted = parse(kBase, {file, box, "particles.count=2"});
  CHECK(asserted.count_must_match_file);
  CHECK(parse(std::string(kBase) + in_file.substr(in_file.find("[initial]")), {box, "packing.phi=0.5"})
            .phi_must_match_file);
}

TEST_CASE("run.discard_steps and run.discard_strain must leave something of the run", "[scene]") {
  CHECK_THROWS_WITH(parse("[run]\nsteps = 100\ndiscard_steps = 100\n"),
                    Contains("run.discard_steps (100) must be smaller than run.steps (100)"));
  // With run.strain the step count comes from dt: checked once it is known.
  const io::Scene s = parse(kBase, {"run.discard_steps=5000"});
  CHECK_THROWS_WITH(
      io::check_run_length(s, 1000, 2.0),
      Contains("run.discard_steps (5000) must be smaller than the run length, 1000 steps") && Contains("run.strain 2"));
  CHECK_NOTHROW(io::check_run_length(s, 5001, 0.4));
  const io::Scene sheared_steps = parse("[shear]\ngammadot_hat = 1e-3\n[run]\nsteps = 1000\ndiscard_strain = 0.5\n");
  CHECK_THROWS_WITH(io::check_run_length(sheared_steps, 1000, 0.1),
                    Contains("run.discard_strain (0.5) must be smaller than the run's strain, 0.1"));
  CHECK_NOTHROW(io::check_run_length(sheared_steps, 1000, 1.0));
}

TEST_CASE("the resolved scene of a run from an initial file leaves out the packing keys and reads back", "[scene]") {
  const auto path = (std::filesystem::temp_directory_path() / "rheodem-test-resolved.csv").string();
  {
    std::ofstream out(path);
    out << io::kParticleCsvHeader << "\n0,1,1,1,1,0,0,0,0,0,0\n1,1,3,3,3,0,0,0,0,0,0\n";
  }
  const io::Scene s =
      parse("[shear]\ngammadot_hat = 1e-3\n[run]\nstrain = 1\n", {"initial.file=" + path, "box.lengths=[5,5,5]"});
  const std::string text = io::resolved_scene_toml(s, 0.01);
  CHECK(text.find("\ncount = ") == std::string::npos);
  CHECK(text.find("\nphi = ") == std::string::npos);
  const io::Scene back = io::parse_scene(text, "resolved", {});
  CHECK(back.initial_file == path);
  CHECK(back.box_lengths->x == 5.0);
}
