// The command line as a user meets it: bad input refused with a clear message and nothing written, every summary
// key present, the final state readable as an initial state, a blow-up stopped with the last good state on disk.
#include <catch2/catch.hpp>
#include <chrono>
#include <fstream>

#include "RunSupport.hpp"

using namespace rheodem;
using Catch::Matchers::Contains;

namespace {
const std::string kTiny =
    "--set particles.count=200 --set run.strain=0.02 --set run.discard_strain=0.005 "
    "--set shear.gammadot_hat=1e-3 --set run.sample_every=10";
std::string scene() {
  std::string quoted(1, '\'');  // built piecewise: GCC 12 warns falsely (-Wrestrict) on "literal" + std::string
  quoted += test::scene_path("default.toml");
  quoted += '\'';
  return quoted;
}
/// The --set lines that continue a run from a state file written by rheodem (its first line gives box and strain).
std::string continue_from(const std::filesystem::path& state_file) {
  const std::string state = test::slurp(state_file);
  const auto lx = state.find("lx=");
  REQUIRE(lx != std::string::npos);
  const double l = std::stod(state.substr(lx + 3));
  const double strain = std::stod(state.substr(state.find("strain=") + 7));
  std::ostringstream sets;
  sets.precision(17);
  sets << " --set initial.file='" << state_file.string() << "' --set box.lengths=[" << l << "," << l << "," << l
       << "] --set box.strain=" << strain;
  return sets.str();
}
}  // namespace

TEST_CASE("bad input: a clear error naming the key, a non-zero exit, nothing written", "[cli]") {
  const auto dir = test::work_dir("cli-bad");
  const auto out = dir / "out";
  struct Case {
    std::string args, expect;
  };
  const std::vector<Case> cases = {
      {"--set fluid.viscosity=1", "unknown key 'fluid.viscosity'"},
      {"--set packing.phi=0.8", "packing.phi must lie in (0, 0.74)"},
      {"--set fluid.eta_hat=-1", "fluid.eta_hat must lie in [0, 100]"},
      {"--set fluid.integration=semi", "fluid.integration must be \"explicit\" or \"implicit\""},
      {"--set fluid.implicit_tolerance=1", "fluid.implicit_tolerance must lie in [1e-12, 0.1]"},
      {"--set particles.count=1", "particles.count must be an integer in [2, 1e8]"},
      {"--set initial.file=/nonexistent.csv --set box.lengths=[5,5,5]", "'/nonexistent.csv' cannot be opened"},
  };
  for (const auto& c : cases) {
    const auto r = test::run_rheodem("run " + scene() + " " + c.args + " --out '" + out.string() + "'", dir);
    INFO(c.args << "\n" << r.err);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.err, Contains(c.expect));
    CHECK_FALSE(std::filesystem::exists(out));
  }
  const auto missing = test::run_rheodem("run /nonexistent/scene.toml --out '" + out.string() + "'", dir);
  CHECK(missing.exit_code == 2);
  CHECK_THAT(missing.err, Contains("cannot be opened"));
  CHECK_FALSE(std::filesystem::exists(out));
}

TEST_CASE("summary.json has every key, and the final state runs again as an initial state", "[cli]") {
  const auto dir = test::work_dir("cli-summary");
  const auto r = test::run_rheodem("run " + scene() + " " + kTiny + " --out '" + (dir / "a").string() + "'", dir);
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  const std::string json = test::slurp(dir / "a" / "summary.json");
  for (const char* key : {"phi", "gammadot_hat", "eta_hat", "St", "N", "steps", "strain", "dt", "wall_seconds",
                          "particle_steps_per_second"}) {
    CHECK_NOTHROW(test::json_number(json, key, false));
  }
  for (const char* key : {"sigma_xy", "pressure", "sigma_xy_contact", "sigma_xy_fluid", "sigma_xy_kinetic",
                          "pressure_contact", "pressure_fluid", "pressure_kinetic", "eta_s", "mu", "I_V", "I_I"}) {
    INFO(key);
    const auto at = json.find(std::string("\"") + key + "\": {");
    REQUIRE(at != std::string::npos);
    CHECK(json.find("\"stderr\":", at) < json.find('}', at));
    CHECK_NOTHROW(test::json_number(json, key));
  }
  CHECK(test::json_number(json, "N", false) == 200);
  CHECK(test::json_number(json, "phi", false) == Approx(0.5));
  CHECK_THAT(r.out, !Contains("nan"));  // an undefined ratio or error is left out or inf, never printed as NaN
  const std::string stress = test::slurp(dir / "a" / "stress.csv");
  CHECK_THAT(stress, Contains("step,time,strain"));

  // Continue from final_state.csv: box and strain from its comment line.
  const auto again = test::run_rheodem("run " + scene() + " " + kTiny + continue_from(dir / "a" / "final_state.csv") +
                                           " --out '" + (dir / "b").string() + "'",
                                       dir);
  INFO(again.err);
  REQUIRE(again.exit_code == 0);
  CHECK(test::json_number(test::slurp(dir / "b" / "summary.json"), "N", false) == 200);
}

TEST_CASE("an unstable run stops with a message naming the step and keeps the last good state", "[cli]") {
  const auto dir = test::work_dir("cli-unstable");
  // dt = 0.9 t0 is far beyond the contact limit (about 0.7 sqrt(m/k_n) per radian of the contact oscillation).
  const auto r = test::run_rheodem(
      "run " + scene() + " " + kTiny + " --set packing.phi=0.6 --set run.dt=0.9 --out '" + (dir / "out").string() + "'",
      dir);
  INFO(r.out << r.err);
  CHECK(r.exit_code == 3);
  CHECK_THAT(r.err, Contains("unstable at step"));
  CHECK(std::filesystem::exists(dir / "out" / "last_good_state.csv"));
  CHECK_FALSE(std::filesystem::exists(dir / "out" / "summary.json"));
}

TEST_CASE("the last good state of an unstable run is a valid initial state", "[cli]") {
  const auto dir = test::work_dir("cli-last-good");
  const auto r = test::run_rheodem(
      "run " + scene() + " " + kTiny + " --set packing.phi=0.6 --set run.dt=0.9 --out '" + (dir / "out").string() + "'",
      dir);
  REQUIRE(r.exit_code == 3);
  const auto again =
      test::run_rheodem("run " + scene() + " " + kTiny + continue_from(dir / "out" / "last_good_state.csv") +
                            " --out '" + (dir / "again").string() + "'",
                        dir);
  INFO(again.err);
  CHECK(again.exit_code == 0);
}

namespace {
std::size_t count_of(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}
}  // namespace

TEST_CASE("on two ranks an error ends every rank with one message and a non-zero exit", "[cli][mpi]") {
  const auto dir = test::work_dir("cli-mpi-faults");
  const auto bad =
      test::run_rheodem("run " + scene() + " --set fluid.viscosity=1 --out '" + (dir / "a").string() + "'", dir, 2);
  INFO(bad.err);
  CHECK(bad.exit_code == 2);
  CHECK(count_of(bad.err, "rheodem: error") == 1);
  CHECK_FALSE(std::filesystem::exists(dir / "a"));

  const auto unstable = test::run_rheodem("run " + scene() + " " + kTiny +
                                              " --set packing.phi=0.6 --set run.dt=0.9 "
                                              "--out '" +
                                              (dir / "b").string() + "'",
                                          dir, 2);
  INFO(unstable.err);
  CHECK(unstable.exit_code == 3);
  CHECK(count_of(unstable.err, "unstable at step") == 1);
  CHECK(std::filesystem::exists(dir / "b" / "last_good_state.csv"));
}

TEST_CASE("a run on two ranks gives the one-rank steady state with deterministic summation", "[cli][mpi]") {
  const auto dir = test::work_dir("cli-mpi-same");
  // kTiny at 400 particles (a key given twice with --set is an error).
  std::string sets = kTiny + " --set parallel.deterministic=true";
  sets.replace(sets.find("particles.count=200"), std::string("particles.count=200").size(), "particles.count=400");
  const auto one = test::run_rheodem("run " + scene() + " " + sets + " --out '" + (dir / "one").string() + "'", dir, 1);
  const auto two = test::run_rheodem("run " + scene() + " " + sets + " --out '" + (dir / "two").string() + "'", dir, 2);
  INFO(one.err << two.err);
  REQUIRE(one.exit_code == 0);
  REQUIRE(two.exit_code == 0);
  // Same bits: the final states are identical files (apart from nothing) and so are the stress series.
  CHECK(test::slurp(dir / "one" / "final_state.csv") == test::slurp(dir / "two" / "final_state.csv"));
  CHECK(test::slurp(dir / "one" / "stress.csv").size() > 100);
  const double s1 = test::json_number(test::slurp(dir / "one" / "summary.json"), "sigma_xy");
  const double s2 = test::json_number(test::slurp(dir / "two" / "summary.json"), "sigma_xy");
  CHECK(s1 == Approx(s2).epsilon(1e-12));  // the stress sums are reduced in a rank-dependent order
}

namespace {
std::string quoted(const std::filesystem::path& p) {
  std::string q(1, '\'');  // built piecewise: GCC 12 warns falsely (-Wrestrict) on "literal" + std::string
  q += p.string();
  q += '\'';
  return q;
}
void write(const std::filesystem::path& p, const std::string& text) {
  std::ofstream out(p);
  out << text;
}
}  // namespace

TEST_CASE("input that ran, hung or misled before: exit 2 with one message naming the cause, nothing written", "[cli]") {
  const auto dir = test::work_dir("cli-inputs");
  const auto out = dir / "out";
  const std::string header = "id,diameter,x,y,z,vx,vy,vz,wx,wy,wz\n";
  std::filesystem::create_directories(dir / "a-directory");
  write(dir / "a-file", "x");
  write(dir / "wrong-header.csv", "id,d,x\n0,1,1\n");
  write(dir / "empty.csv", "");
  write(dir / "overlap.csv", header + "0,1,1,1,1,0,0,0,0,0,0\n1,1,1.3,1,1,0,0,0,0,0,0\n2,1,5,5,5,0,0,0,0,0,0\n");
  write(dir / "fast.csv", header + "0,1,1,1,1,0,0,0,0,0,0\n4,1,5,5,5,0,0,1e5,0,0,0\n2,1,8,8,8,0,0,0,0,0,0\n");
  write(dir / "empty-section.toml", "[solver]\n[shear]\ngammadot_hat = 1e-3\n[run]\nstrain = 0.01\n");
  const std::string box = " --set box.lengths=[10,10,10]";
  // kTiny without particles.count, which an initial file would contradict.
  const std::string tiny = kTiny.substr(kTiny.find("--set run.strain"));
  struct Case {
    std::string args, expect;
  };
  const std::vector<Case> cases = {
      {scene() + " " + kTiny + " --set output.trajectory_strain=inf",
       "output.trajectory_strain must be > 0 (a finite number in (0, 1e6])"},
      {scene() + " --set particles.count=1000000000",
       "particles.count = 1000000000 must be an integer in [2, 1e8]: a run of that many spheres needs about"},
      {quoted(dir / "a-directory") + " --set run.steps=1", "is a directory, not a scene (TOML) file"},
      {scene() + " " + tiny + " --set initial.file=" + quoted(dir / "a-directory") + box,
       "a-directory' is a directory, not a particle CSV or LAMMPS data file"},
      {scene() + " " + tiny + " --set initial.file=" + quoted(dir / "wrong-header.csv") + box,
       "was read as a particle CSV (its name ends in .csv"},
      {scene() + " " + tiny + " --set initial.file=" + quoted(dir / "empty.csv") + box, "empty.csv' is empty"},
      {scene() + " " + kTiny + " --set run.discard_steps=100000000",
       "run.discard_steps (100000000) must be smaller than the run length"},
      {scene() + " " + kTiny + " --set packing.phi=0.7 --set run.max_overlap=0.1",
       "the random packing leaves overlaps of 0.14 - 0.2 d_ij at this phi"},
      {scene() + " --set particles.count=2", "particles.count = 2 is too small for the box and its cut-offs"},
      {scene() + " " + kTiny + " --set run.sample_every=20", "--set run.sample_every is given twice"},
      {quoted(dir / "empty-section.toml"), "unknown section [solver]"},
      {scene() + " " + tiny + " --set particles.seed=5 --set initial.file=" + quoted(dir / "overlap.csv") + box,
       "particles.seed is given with initial.file"},
      {scene() + " " + tiny + " --set initial.file=" + quoted(dir / "overlap.csv") + box,
       "particles 0 and 1 of initial.file"},
      {scene() + " " + tiny + " --set initial.file=" + quoted(dir / "fast.csv") + box, "particle 4 of initial.file"},
      {scene() + " " + tiny + " --set initial.file=" + quoted(dir / "fast.csv") + box + " --set packing.phi=0.5",
       "packing.phi = 0.5 is given with initial.file"},
  };
  for (const auto& c : cases) {
    const auto start = std::chrono::steady_clock::now();
    const auto r = test::run_rheodem("run " + c.args + " --out " + quoted(out), dir);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    INFO(c.args << "\n" << r.err);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.err, Contains(c.expect));
    CHECK(count_of(r.err, "rheodem: error:") == 1);
    CHECK_FALSE(std::filesystem::exists(out));
    CHECK(seconds < 10.0);  // each is refused before any packing or allocation (well under 1 s when idle)
  }
  // Heavy overlaps and absurd velocities are not blamed on the time step.
  const auto overlap =
      test::run_rheodem("run " + scene() + " " + tiny + " --set initial.file=" + quoted(dir / "overlap.csv") + box +
                            " --out " + quoted(out),
                        dir);
  CHECK_THAT(overlap.err, !Contains("time step"));
}

TEST_CASE("a bad output directory is named, exit 2, before anything runs", "[cli]") {
  const auto dir = test::work_dir("cli-out");
  write(dir / "a-file", "x");
  for (const auto& [where, expect] : std::vector<std::pair<std::string, std::string>>{
           {(dir / "a-file" / "sub").string(),
            "cannot be created: '" + (dir / "a-file").string() + "' on its path is a regular file"},
           {(dir / "a-file").string(), "a-file' (--out) is a regular file, not a directory"}}) {
    const auto r = test::run_rheodem("run " + scene() + " " + kTiny + " --out '" + where + "'", dir);
    INFO(r.err);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.err, Contains("rheodem: error: output directory '" + where + "'") && Contains(expect));
    CHECK_THAT(r.err, !Contains("filesystem error"));
  }
}

TEST_CASE("a random packing above jamming warns with the overlaps it starts with, and runs", "[cli]") {
  const auto dir = test::work_dir("cli-dense");
  const auto r =
      test::run_rheodem("run " + scene() + " " + kTiny + " --set packing.phi=0.739 --out " + quoted(dir / "out"), dir);
  INFO(r.err);
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.err, Contains("rheodem: warning: packing.phi = 0.739 is above the jamming density") &&
                        Contains("0.26 - 0.33 d_ij at most"));
}

TEST_CASE("the command line: unknown subcommands are named, analyze --from-strain must be finite", "[cli]") {
  const auto dir = test::work_dir("cli-commands");
  const auto unknown = test::run_rheodem("frobnicate", dir);
  CHECK(unknown.exit_code == 2);
  CHECK_THAT(unknown.err, Contains("unknown subcommand 'frobnicate'; the subcommands are run, keys, export, analyze"));
  const auto none = test::run_rheodem("", dir);
  CHECK(none.exit_code == 2);
  CHECK_THAT(none.err, Contains("a subcommand is required: run, keys, export, analyze"));
  for (const char* bad : {"nan", "inf", "-1"}) {
    const auto r = test::run_rheodem(std::string("analyze ") + quoted(dir / "run.h5") + " --from-strain " + bad, dir);
    INFO(bad << ": " << r.err);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.err, Contains("--from-strain must be a finite number >= 0"));
  }
}

TEST_CASE("on two ranks a preflight error ends both with one message and exit 2", "[cli][mpi]") {
  const auto dir = test::work_dir("cli-mpi-preflight");
  write(dir / "a-file", "x");
  const auto r = test::run_rheodem("run " + scene() + " " + kTiny + " --out " + quoted(dir / "a-file" / "sub"), dir, 2);
  INFO(r.err);
  CHECK(r.exit_code == 2);
  CHECK(count_of(r.err, "rheodem: error:") == 1);
  CHECK_THAT(r.err, Contains("is a regular file, not a directory"));
}

TEST_CASE("a random packing beyond the memory is refused at once, with the estimate and the limit", "[cli]") {
  const auto dir = test::work_dir("cli-memory");
  // ulimit -v 2 GB: RLIMIT_AS is one of the limits the estimate is compared with (the machine's memory another).
  const std::string cmd = "bash -c \"ulimit -v 2000000 && '" + std::string(RHEODEM_EXECUTABLE) + "' run " + scene() +
                          " --set particles.count=5000000 --out '" + (dir / "out").string() + "'\" 2> '" +
                          (dir / "stderr.txt").string() + "'";
  const auto start = std::chrono::steady_clock::now();
  const int status = std::system(cmd.c_str());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::string err = test::slurp(dir / "stderr.txt");
  INFO(err);
  CHECK(WEXITSTATUS(status) == 2);
  CHECK_THAT(err, Contains("5000000 particles need about") && Contains("GB of memory per process") &&
                      Contains("RLIMIT_AS (ulimit -v)"));
  CHECK(seconds < 10.0);  // no packing made: about half a second, MPI start-up included
  CHECK_FALSE(std::filesystem::exists(dir / "out"));
}
