// LAMMPS data files (atom_style sphere) as initial.file: read back exactly, triclinic cells mapped onto rheodem's
// mid-plane-sheared cell with the same lattice, every malformed file refused naming file and line, and a file
// written by LAMMPS itself (when `lmp` is installed) read to LAMMPS' own fractional coordinates.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "core/Box.hpp"
#include "io/LammpsData.hpp"
#include "io/ParticleCsv.hpp"
#include "io/Scene.hpp"

using namespace rheodem;
using Catch::Matchers::Contains;

namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("rheodem-test-" + name)).string();
}

std::string write_file(const std::string& name, const std::string& body) {
  const std::string path = temp_path(name);
  std::ofstream out(path);
  out << body;
  return path;
}

/// Shortest distance between a and b over the periodic images of the lattice a1 = (lx, 0, 0), a2 = (xy, ly, 0),
/// a3 = (0, 0, lz), by brute force over 9 x 5 x 5 images (enough for |xy| < 2 lx and points in or near a cell).
double lattice_distance(const core::Vec3& a, const core::Vec3& b, const core::Vec3& l, double xy) {
  double best = 1e300;
  for (int i = -4; i <= 4; ++i)
    for (int j = -2; j <= 2; ++j)
      for (int k = -2; k <= 2; ++k) {
        const core::Vec3 d{b.x - a.x + i * l.x + j * xy, b.y - a.y + j * l.y, b.z - a.z + k * l.z};
        best = std::min(best, std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z));
      }
  return best;
}

const char* kOrthogonal =
    "LAMMPS data file via write_data, version 29 Sep 2021, timestep = 0\n"
    "\n"
    "3 atoms\n"
    "1 atom types\n"
    "\n"
    "-2.5 3.5 xlo xhi\n"
    "1.25 6.25 ylo yhi  # a comment\n"
    "-8 -4 zlo zhi\n"
    "\n"
    "Masses\n"
    "\n"
    "1 0.5235987755982988\n"
    "\n"
    "Atoms # sphere\n"
    "\n"
    "7 1 1.4 1 -1.25 2.5 -7.75 0 0 0\n"
    "2 1 1 2.5 0.125 6.125 -4.5\n"
    "11 1 1 1 3.375 1.25 -8 1 -1 0\n"
    "\n"
    "Velocities\n"
    "\n"
    "2 0.5 -0.25 0.125 1 2 3\n"
    "11 0 0 0 0 0 0\n"
    "7 -1e-3 2e-3 3.5e-3 -4 5 -6\n";

}  // namespace

TEST_CASE("lammps data: an orthogonal file reads back exactly, relative to its origin", "[lammps]") {
  const std::string path = write_file("ortho.data", kOrthogonal);
  CHECK_FALSE(io::is_particle_csv(path));
  const io::LammpsData d = io::read_lammps_data(path);
  CHECK(d.lengths.x == 6.0);
  CHECK(d.lengths.y == 5.0);
  CHECK(d.lengths.z == 4.0);
  CHECK(d.strain == 0.0);
  CHECK(d.origin.x == -2.5);
  CHECK(d.origin.y == 1.25);
  CHECK(d.origin.z == -8.0);
  CHECK(d.has_velocities);
  REQUIRE(d.particles.size() == 3);
  const auto& a = d.particles[0];  // file order
  CHECK(a.id == 7);
  CHECK(a.diameter == 1.4);
  CHECK(a.position.x == 1.25);
  CHECK(a.position.y == 1.25);
  CHECK(a.position.z == 0.25);
  CHECK(a.velocity.x == -1e-3);
  CHECK(a.velocity.y == 2e-3);
  CHECK(a.velocity.z == 3.5e-3);
  CHECK(a.omega.x == -4.0);
  CHECK(a.omega.y == 5.0);
  CHECK(a.omega.z == -6.0);
  const auto& b = d.particles[1];
  CHECK(b.id == 2);
  CHECK(b.diameter == 1.0);
  CHECK(b.position.x == 2.625);
  CHECK(b.position.y == 4.875);
  CHECK(b.position.z == 3.5);
  CHECK(b.velocity.x == 0.5);
  CHECK(b.omega.z == 3.0);
  // On the lower faces exactly: kept at 0, images ignored.
  CHECK(d.particles[2].id == 11);
  CHECK(d.particles[2].position.y == 0.0);
  CHECK(d.particles[2].position.z == 0.0);
  CHECK(d.particles[2].position.x == 5.875);

  // Without Velocities: at rest.
  std::string no_velocities = kOrthogonal;
  no_velocities = no_velocities.substr(0, no_velocities.find("Velocities"));
  const io::LammpsData rest = io::read_lammps_data(write_file("rest.data", no_velocities));
  CHECK_FALSE(rest.has_velocities);
  for (const auto& p : rest.particles) {
    CHECK(p.velocity.x == 0.0);
    CHECK(p.velocity.y == 0.0);
    CHECK(p.velocity.z == 0.0);
    CHECK(p.omega.z == 0.0);
  }
}

TEST_CASE("lammps data: a triclinic cell keeps fractional coordinates and every distance", "[lammps]") {
  // LAMMPS' cell: x = xlo + Lx s_x + xy s_y. Known fractional coordinates, near faces and corners too.
  const core::Vec3 lo{1.0, -2.0, 0.5}, l{4.0, 5.0, 3.0};
  const std::vector<core::Vec3> s = {{0.1, 0.2, 0.3}, {0.9, 0.95, 0.05},  {0.0, 0.0, 0.0},   {0.999, 0.001, 0.5},
                                     {0.5, 0.5, 0.5}, {0.02, 0.98, 0.97}, {0.75, 0.3, 0.999}};
  for (const double xy : {1.5, -1.9, 3.0, -6.5}) {  // the last two beyond Lx/2: reduced by a1 and 2 a1
    INFO("xy = " << xy);
    std::ostringstream file;
    file.precision(17);
    file << "title\n" << s.size() << " atoms\n1 atom types\n";
    file << lo.x << " " << lo.x + l.x << " xlo xhi\n"
         << lo.y << " " << lo.y + l.y << " ylo yhi\n"
         << lo.z << " " << lo.z + l.z << " zlo zhi\n"
         << xy << " 0 0 xy xz yz\n\nAtoms # sphere\n\n";
    std::vector<core::Vec3> x;
    for (std::size_t i = 0; i < s.size(); ++i) {
      x.push_back({lo.x + l.x * s[i].x + xy * s[i].y, lo.y + l.y * s[i].y, lo.z + l.z * s[i].z});
      file << i + 1 << " 1 1 1 " << x[i].x << " " << x[i].y << " " << x[i].z << "\n";
    }
    const io::LammpsData d = io::read_lammps_data(write_file("tri.data", file.str()));
    REQUIRE(d.particles.size() == s.size());
    CHECK(d.file_tilt == xy);
    const double reduced = xy - std::round(xy / l.x) * l.x;
    CHECK(std::abs(reduced) <= 0.5 * l.x);
    CHECK(d.strain * l.y == Approx(reduced).margin(1e-14));
    const core::Box box(d.lengths, 0.0, d.strain);
    for (std::size_t i = 0; i < s.size(); ++i) {
      const core::Vec3 t = box.to_fractional(d.particles[i].position);
      for (int a = 0; a < 3; ++a) {
        CHECK(t[a] >= 0.0);
        CHECK(t[a] < 1.0);
      }
      if (reduced == xy) {
        // Same cell: the same fractional coordinates (modulo 1: s = 0 may come back as 1 − ulp, wrapped to 0).
        for (int a = 0; a < 3; ++a) {
          const double ds = t[a] - s[i][a];
          CHECK(std::abs(ds - std::round(ds)) < 1e-12);
        }
      }
      // The physical packing: every pair at the same minimal-image distance in the file's lattice and in rheodem's.
      for (std::size_t j = 0; j < i; ++j) {
        CHECK(lattice_distance(d.particles[i].position, d.particles[j].position, d.lengths, box.tilt()) ==
              Approx(lattice_distance(x[i], x[j], l, xy)).margin(1e-12));
      }
      // And each position is the file's plus the rigid shift (xlo + xy/2, ylo, zlo), up to a lattice vector.
      const core::Vec3 shifted{x[i].x - lo.x - 0.5 * box.tilt(), x[i].y - lo.y, x[i].z - lo.z};
      CHECK(lattice_distance(d.particles[i].position, shifted, d.lengths, box.tilt()) == Approx(0.0).margin(1e-12));
    }
  }
}

TEST_CASE("lammps data: malformed files are refused naming the file, the line and the problem", "[lammps]") {
  const std::string head = "title\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n\nAtoms # sphere\n\n";
  const std::string atoms = "1 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 1.5 1.5\n3 1 1 1 2.5 2.5 2.5\n";
  auto read = [](const std::string& name, const std::string& body) {
    return io::read_lammps_data(write_file(name, body));
  };
  const std::string p = temp_path("bad.data");
  // Sanity: the good file reads.
  CHECK(read("bad.data", head + atoms).particles.size() == 3);

  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 1 1.5 1.5 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":10:") && Contains("6 columns") && Contains("atom_style sphere"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5 0 0\n2 1 1 1 1.5 1.5 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":9:") && Contains("9 columns"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n1 1 1 1 1.5 1.5 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":10:") && Contains("duplicate atom-ID 1"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 1.5 1.5\n\nVelocities\n\n"),
                    Contains(p + ":7:") && Contains("Atoms section has 2 lines, the header says 3 atoms"));
  CHECK_THROWS_WITH(read("bad.data", head + atoms + "4 1 1 1 3.5 3.5 3.5\n"),
                    Contains("Atoms section has 4 lines, the header says 3 atoms"));
  CHECK_THROWS_WITH(
      read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 1.5 1.5\n"),
      Contains(p + ":10:") && Contains("ends after 2 lines of the Atoms section") && Contains("truncated"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 1.5 1.5\n3 1 1 1 2."),
                    Contains(p + ":11:") && Contains("5 columns"));
  CHECK_THROWS_WITH(read("bad.data", "title\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n\nMasses\n\n1 1\n"),
                    Contains(p + ":9:") && Contains("no Atoms section"));
  CHECK_THROWS_WITH(read("bad.data", "title\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n"),
                    Contains(p + ":4:") && Contains("no 'zlo zhi' line"));
  CHECK_THROWS_WITH(read("bad.data", "title\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\nAtoms\n" + atoms),
                    Contains(p + ":5:") && Contains("no 'N atoms' line") && Contains("particle CSV"));
  CHECK_THROWS_WITH(
      read("bad.data", "title\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n1 0.5 0 xy xz yz\nAtoms\n" + atoms),
      Contains(p + ":6:") && Contains("xz and yz must be 0") && Contains("xy plane only"));
  CHECK_THROWS_WITH(
      read("bad.data", "title\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n1 0 -0.1 xy xz yz\nAtoms\n" + atoms),
      Contains("yz = -0.1"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 abc 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":10:") && Contains("y (column 6, 'abc') is not a finite number"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1.5 1 1 1.5 1.5 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":10:") && Contains("atom-type") && Contains("not an integer"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 0 1 1.5 1.5 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":10:") && Contains("diameter must be > 0"));
  CHECK_THROWS_WITH(read("bad.data", head + "0 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 1.5 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":9:") && Contains("atom-ID must be an integer in [1, 2^32)"));
  CHECK_THROWS_WITH(read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 4.01 1.5\n3 1 1 1 2.5 2.5 2.5\n"),
                    Contains(p + ":10:") && Contains("atom 2 at (1.5, 4.01, 1.5) lies outside the box"));
  // Round-off outside a face is wrapped, not refused.
  const auto edge = read("bad.data", head + "1 1 1 1 0.5 0.5 0.5\n2 1 1 1 1.5 4.000001 1.5\n3 1 1 1 -1e-6 2.5 2.5\n");
  CHECK(edge.particles[1].position.y == Approx(1e-6).margin(1e-12));
  CHECK(edge.particles[2].position.x == Approx(4.0 - 1e-6).margin(1e-12));
  CHECK_THROWS_WITH(read("bad.data", "title\n3 atoms\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\nAtoms # full\n" + atoms),
                    Contains(p + ":6:") && Contains("atom_style full") && Contains("atom_style sphere only"));
  CHECK_THROWS_WITH(
      read("bad.data", head + atoms + "\nVelocities\n\n1 0 0 0 0 0 0\n2 0 0 0 0 0\n3 0 0 0 0 0 0\n"),
      Contains(p + ":16:") && Contains("Velocities line has 6 columns") && Contains("atom-ID vx vy vz wx wy wz"));
  CHECK_THROWS_WITH(read("bad.data", head + atoms + "\nVelocities\n\n1 0 0 0 0 0 0\n2 0 0 0 0 0 0\n9 0 0 0 0 0 0\n"),
                    Contains(p + ":17:") && Contains("atom-ID 9 is not in Atoms"));
  CHECK_THROWS_WITH(read("bad.data", head + atoms + "\nVelocities\n\n1 0 0 0 0 0 0\n2 0 0 0 0 0 0\n"),
                    Contains("ends after 2 lines of the Velocities section") && Contains("truncated"));
  CHECK_THROWS_WITH(read("bad.data", head + atoms + "Atoms\n" + atoms), Contains("a second Atoms section"));
  CHECK_THROWS_WITH(io::read_lammps_data("/nonexistent/x.data"),
                    Contains("/nonexistent/x.data") && Contains("cannot be opened"));
}

TEST_CASE("lammps data: initial.file tells a particle CSV from a LAMMPS file, whose box is not given twice",
          "[lammps][scene]") {
  const std::string csv =
      write_file("detect.csv", "# box lx=5\n\n  id, diameter,x,y,z,vx,vy,vz,wx,wy,wz\n0,1,1,1,1,0,0,0,0,0,0\n");
  const std::string data = write_file("detect.data", kOrthogonal);
  CHECK(io::is_particle_csv(csv));
  CHECK_FALSE(io::is_particle_csv(data));
  CHECK_FALSE(io::is_particle_csv(write_file("detect-typo.csv", "# c\nid,diameter,x,y,z\n")));
  CHECK_FALSE(io::is_particle_csv("/nonexistent/x.csv"));

  const std::string base = "[shear]\ngammadot_hat = 1e-3\n[run]\nstrain = 0.5\n";
  const io::Scene from_csv = io::parse_scene(base, "s.toml", {"initial.file=" + csv, "box.lengths=[5,5,5]"});
  CHECK_FALSE(from_csv.initial_lammps);
  CHECK_THROWS_WITH(io::parse_scene(base, "s.toml", {"initial.file=" + csv}), Contains("needs box.lengths"));

  const io::Scene s = io::parse_scene(base, "s.toml", {"initial.file=" + data});
  CHECK(s.initial_lammps);
  CHECK_FALSE(s.box_lengths);
  CHECK_THROWS_WITH(io::parse_scene(base, "s.toml", {"initial.file=" + data, "box.lengths=[6,5,4]"}),
                    Contains("box.lengths must not be given with a LAMMPS data file") && Contains(data) &&
                        Contains("come from the file"));
  CHECK_THROWS_WITH(io::parse_scene(base, "s.toml", {"initial.file=" + data, "box.strain=0"}),
                    Contains("box.strain must not be given with a LAMMPS data file"));

  // The resolved scene reads back (without box keys) to the same scene.
  const std::string text = io::resolved_scene_toml(s, 0.01);
  CHECK_THAT(text, Contains("from the LAMMPS data file"));
  const io::Scene back = io::parse_scene(text, "resolved", {});
  CHECK(back.initial_lammps);
  CHECK(back.initial_file == data);
  CHECK_FALSE(back.box_lengths);
  CHECK(*back.strain == 0.5);
}

TEST_CASE("lammps data: a file written by LAMMPS reads to LAMMPS' own fractional coordinates", "[lammps]") {
  if (std::system("command -v lmp > /dev/null 2>&1") != 0) {
    WARN("lmp (LAMMPS) is not installed: the check against a file LAMMPS wrote is skipped");
    return;
  }
  const auto dir = std::filesystem::temp_directory_path() / "rheodem-test-lmp";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  // Random spheres in a tilted cell away from the origin; velocities and spins set; LAMMPS' scaled coordinates
  // xs ys zs (the fractional coordinates of its triclinic cell) and velocities dumped alongside the data file.
  {
    std::ofstream in(dir / "in.make");
    in << "units lj\natom_style sphere\nboundary p p p\n"
          "region cell prism -1.5 4.5 2 7 -3 1 2.25 0 0 units box\ncreate_box 2 cell\n"
          "create_atoms 1 random 40 4711 NULL\ncreate_atoms 2 random 10 815 NULL\n"
          "set type 1 diameter 1.0\nset type 2 diameter 1.4\nset type 2 density 3.0\n"
          "velocity all create 1.0 12345 loop geom\n"
          "set group all omega 0.25 -0.5 0.75\n"
          "write_data lmp.data\n"
          "write_dump all custom lmp.dump id xs ys zs vx vy vz omegax omegay omegaz diameter "
          "modify format float %.17g\n";
  }
  const std::string cmd = "cd '" + dir.string() +
                          "' && OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 lmp -in in.make -log none "
                          "-screen none > lmp.out 2>&1";
  REQUIRE(std::system(cmd.c_str()) == 0);
  const io::LammpsData d = io::read_lammps_data((dir / "lmp.data").string());
  REQUIRE(d.particles.size() == 50);
  CHECK(d.lengths.x == 6.0);
  CHECK(d.lengths.y == 5.0);
  CHECK(d.lengths.z == 4.0);
  CHECK(d.strain == 2.25 / 5.0);
  CHECK(d.origin.x == -1.5);
  CHECK(d.has_velocities);

  // The dump: ITEM lines, then "id xs ys zs vx vy vz omegax omegay omegaz diameter" per atom.
  std::ifstream dump(dir / "lmp.dump");
  std::map<std::int64_t, std::vector<double>> lammps;
  std::string line;
  while (std::getline(dump, line)) {
    if (line.rfind("ITEM: ATOMS", 0) == 0) break;
  }
  while (std::getline(dump, line)) {
    std::istringstream fields(line);
    std::int64_t id = 0;
    std::vector<double> v(10);
    fields >> id;
    for (auto& x : v) fields >> x;
    lammps[id] = v;
  }
  REQUIRE(lammps.size() == 50);
  const core::Box box(d.lengths, 0.0, d.strain);
  std::size_t large = 0;
  for (const auto& p : d.particles) {
    INFO("atom " << p.id);
    REQUIRE(lammps.count(p.id) == 1);
    const auto& v = lammps[p.id];
    const core::Vec3 s = box.to_fractional(p.position);
    for (int a = 0; a < 3; ++a) {
      // The same point of the cell, modulo round-off at a face (s = 1 - tiny wraps to 0 in one and not the other).
      const double ds = s[a] - v[static_cast<std::size_t>(a)];
      CHECK(std::abs(ds - std::round(ds)) < 1e-12);
    }
    CHECK(p.velocity.x == v[3]);
    CHECK(p.velocity.y == v[4]);
    CHECK(p.velocity.z == v[5]);
    CHECK(p.omega.x == 0.25);
    CHECK(p.omega.y == -0.5);
    CHECK(p.omega.z == 0.75);
    CHECK(p.diameter == v[9]);
    if (p.diameter == 1.4) ++large;
  }
  CHECK(large == 10);
}
