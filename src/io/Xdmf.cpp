#include "io/Xdmf.hpp"

#include <ostream>

#include "io/AtomicFile.hpp"

namespace rheodem::io {

namespace {

std::string xml_escaped(const std::string& s) {
  std::string out;
  for (const char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

struct Field {
  const char* name;     // attribute name shown in ParaView
  const char* dataset;  // under /particles/all
  const char* number;   // XDMF NumberType
  int precision;        // bytes
  bool per_frame;       // F×N×3 "value" of a time-dependent group, else a fixed [N] dataset
};

// The order ParaView lists them in; the Geometry is position/value.
constexpr Field kFields[] = {
    {"diameter", "diameter", "Float", 8, false},
    {"id", "id", "Int", 8, false},
    {"species", "species", "Int", 4, false},
    {"velocity", "velocity/value", "Float", 8, true},
    {"angular_velocity", "angular_velocity/value", "Float", 8, true},
    {"force", "force/value", "Float", 8, true},
    {"image", "image/value", "Int", 4, true},
};

/// A HyperSlab DataItem: record `frame` (1 × N × 3) of the F × N × 3 dataset `path` in the HDF5 file.
void write_record(std::ostream& out, const std::string& indent, const std::string& h5, const char* path,
                  const char* number, int precision, std::size_t frame, std::size_t frames, std::size_t n) {
  out << indent << "<DataItem ItemType=\"HyperSlab\" Type=\"HyperSlab\" Dimensions=\"1 " << n << " 3\">\n"
      << indent << "  <DataItem Dimensions=\"3 3\" NumberType=\"Int\" Format=\"XML\">" << frame << " 0 0 1 1 1 1 " << n
      << " 3</DataItem>\n"
      << indent << "  <DataItem Dimensions=\"" << frames << ' ' << n << " 3\" NumberType=\"" << number
      << "\" Precision=\"" << precision << "\" Format=\"HDF\">" << h5 << ":/particles/all/" << path << "</DataItem>\n"
      << indent << "</DataItem>\n";
}

}  // namespace

void write_run_xdmf(const std::string& xdmf_path, const std::string& h5_name, std::size_t particles,
                    std::span<const double> frame_times) {
  const std::string h5 = xml_escaped(h5_name);
  const std::size_t n = particles, frames = frame_times.size();
  AtomicFile file(xdmf_path);
  std::ostream& out = file.stream();  // precision 17: times round-trip
  out << "<?xml version=\"1.0\" ?>\n"
      << "<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
      << "<!-- rheodem trajectory: " << frames << " frames of " << n << " particles in " << h5
      << " (docs/output.md) -->\n"
      << "<Xdmf Version=\"2.0\">\n"
      << "  <Domain>\n"
      << "    <Grid Name=\"trajectory\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < frames; ++k) {
    out << "      <Grid Name=\"frame " << k << "\" GridType=\"Uniform\">\n"
        << "        <Time Value=\"" << frame_times[k] << "\"/>\n"
        << "        <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\" NodesPerElement=\"1\"/>\n"
        << "        <Geometry GeometryType=\"XYZ\">\n";
    write_record(out, "          ", h5, "position/value", "Float", 8, k, frames, n);
    out << "        </Geometry>\n";
    for (const Field& f : kFields) {
      out << "        <Attribute Name=\"" << f.name << "\" AttributeType=\"" << (f.per_frame ? "Vector" : "Scalar")
          << "\" Center=\"Node\">\n";
      if (f.per_frame) {
        write_record(out, "          ", h5, f.dataset, f.number, f.precision, k, frames, n);
      } else {
        out << "          <DataItem Dimensions=\"" << n << "\" NumberType=\"" << f.number << "\" Precision=\""
            << f.precision << "\" Format=\"HDF\">" << h5 << ":/particles/all/" << f.dataset << "</DataItem>\n";
      }
      out << "        </Attribute>\n";
    }
    out << "      </Grid>\n";
  }
  out << "    </Grid>\n"
      << "  </Domain>\n"
      << "</Xdmf>\n";
  file.commit();
}

}  // namespace rheodem::io
