// `rheodem run` from a LAMMPS data file: 64 spheres on a lattice in a tilted cell away from the origin, at rest and
// out of each other's reach, so nothing moves. The run must take its box and strain from the file, and the final
// state must hold the same points of space (the translation by (xlo + xy/2, ylo, zlo) of io/LammpsData.hpp).
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <set>

#include "RunSupport.hpp"

using namespace rheodem;
using Catch::Matchers::Contains;

TEST_CASE("lammps data: rheodem run starts from a triclinic LAMMPS data file, in its box and at its strain",
          "[cli][lammps]") {
  const auto dir = test::work_dir("cli-lammps");
  const double l = 6.0, xy = 1.2, lo[3] = {-3.0, 10.0, 0.5};
  // Lattice spacing 1.5 in fractional steps of 1/4 (neighbours 1.5 apart, > d + the 0.05 d lubrication cut-off).
  struct Point {
    double x, y, z;
  };
  std::vector<Point> expected;  // rheodem's position: the LAMMPS one less (xlo + xy/2, ylo, zlo)
  {
    std::ofstream data(dir / "lattice.data");
    data.precision(17);
    data << "64 spheres on a sheared lattice\n\n64 atoms\n1 atom types\n\n"
         << lo[0] << " " << lo[0] + l << " xlo xhi\n"
         << lo[1] << " " << lo[1] + l << " ylo yhi\n"
         << lo[2] << " " << lo[2] + l << " zlo zhi\n"
         << xy << " 0 0 xy xz yz\n\nMasses\n\n1 0.5235987755982988\n\nAtoms # sphere\n\n";
    int id = 101;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j)
        for (int k = 0; k < 4; ++k) {
          const double s[3] = {(i + 0.5) / 4, (j + 0.5) / 4, (k + 0.5) / 4};
          const double x = lo[0] + l * s[0] + xy * s[1], y = lo[1] + l * s[1], z = lo[2] + l * s[2];
          data << id++ << " 1 1.0 1.0 " << x << " " << y << " " << z << " 0 0 0\n";
          expected.push_back({x - lo[0] - 0.5 * xy, y - lo[1], z - lo[2]});
        }
  }
  {
    std::ofstream scene(dir / "scene.toml");
    scene << "[initial]\nfile = \"lattice.data\"\n[fluid]\neta_hat = 2.15e-3\n[shear]\ngammadot_hat = 1e-3\n"
             "[run]\nstrain = 0.01\nsample_every = 10\n";
  }
  const auto r =
      test::run_rheodem("run '" + (dir / "scene.toml").string() + "' --out '" + (dir / "out").string() + "'", dir);
  INFO(r.out << r.err);
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.out, Contains("N = 64"));
  const std::string json = test::slurp(dir / "out" / "summary.json");
  CHECK(test::json_number(json, "N", false) == 64);
  CHECK(test::json_number(json, "lx", false) == l);
  CHECK(test::json_number(json, "ly", false) == l);
  CHECK(test::json_number(json, "lz", false) == l);
  const double strain = test::json_number(json, "strain", false);
  CHECK(strain == Approx(0.01).epsilon(0.05));
  const double tilt = test::json_number(json, "tilt", false);
  CHECK(tilt == Approx(xy + strain * l).epsilon(1e-9));  // the file's tilt, advanced by the run's strain
  CHECK(test::json_number(json, "phi", false) == Approx(64 * std::numbers::pi / 6 / (l * l * l)).epsilon(1e-12));

  // The final state: the same 64 ids, each at its starting point of space (modulo the final lattice), at rest.
  std::ifstream state(dir / "out" / "final_state.csv");
  std::string line;
  std::set<long> ids;
  std::size_t rows = 0;
  while (std::getline(state, line)) {
    if (line.empty() || line[0] == '#' || line[0] == 'i') continue;
    std::vector<double> f;
    std::stringstream in(line);
    for (std::string cell; std::getline(in, cell, ',');) f.push_back(std::stod(cell));
    REQUIRE(f.size() == 11);
    ++rows;
    const long id = std::lround(f[0]);
    ids.insert(id);
    REQUIRE(id >= 101);
    REQUIRE(id < 165);
    const Point& e = expected[static_cast<std::size_t>(id - 101)];
    double best = 1e300;
    for (int i = -2; i <= 2; ++i)
      for (int j = -1; j <= 1; ++j)
        for (int k = -1; k <= 1; ++k) {
          const double dx = f[2] - e.x + i * l + j * tilt, dy = f[3] - e.y + j * l, dz = f[4] - e.z + k * l;
          best = std::min(best, std::sqrt(dx * dx + dy * dy + dz * dz));
        }
    INFO("id " << id);
    CHECK(best < 1e-9);
    CHECK(std::abs(f[5]) + std::abs(f[6]) + std::abs(f[7]) < 1e-12);  // no Velocities section: at rest
  }
  CHECK(rows == 64);
  CHECK(ids.size() == 64);
  CHECK_THAT(test::slurp(dir / "out" / "final_state.csv"), Contains("box lx=6 ly=6 lz=6 strain=0.2"));

  // Exported as a LAMMPS dump, the particles keep the data file's ids (101…164), not shifted by one.
  const auto dump = test::run_rheodem("export '" + (dir / "out" / "run.h5").string() + "' --lammps-dump '" +
                                          (dir / "out.dump").string() + "' --frames -1",
                                      dir);
  INFO(dump.out << dump.err);
  REQUIRE(dump.exit_code == 0);
  {
    std::ifstream in(dir / "out.dump");
    std::string text;
    while (std::getline(in, text) && text.rfind("ITEM: ATOMS", 0) != 0) {
    }
    std::vector<long> dumped;
    while (std::getline(in, text) && !text.empty()) dumped.push_back(std::stol(text.substr(0, text.find(' '))));
    REQUIRE(dumped.size() == 64);
    CHECK(dumped.front() == 101);
    CHECK(dumped.back() == 164);
  }

  // The box is the file's: giving it again is refused before anything is written.
  const auto twice = test::run_rheodem(
      "run '" + (dir / "scene.toml").string() + "' --set box.lengths=[6,6,6] --out '" + (dir / "twice").string() + "'",
      dir);
  CHECK(twice.exit_code == 2);
  CHECK_THAT(twice.err, Contains("box.lengths must not be given with a LAMMPS data file"));
  CHECK_FALSE(std::filesystem::exists(dir / "twice"));
}
