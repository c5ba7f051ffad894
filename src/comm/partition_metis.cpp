// The one place that calls METIS.
#include <metis.h>

#include <stdexcept>
#include <string>

#include "comm/CellDecomposition.hpp"
#include "core/CellGrid.hpp"

namespace rheodem::comm {

std::vector<int> partition_cells_metis(const std::array<int, 3>& cells, const std::vector<std::int64_t>& weight,
                                       int parts) {
  const idx_t n = static_cast<idx_t>(cells[0]) * cells[1] * cells[2];
  if (static_cast<std::size_t>(n) != weight.size()) throw std::invalid_argument("cell weights of the wrong size");
  if (parts == 1) return std::vector<int>(weight.size(), 0);
  const core::CellGrid grid{cells};
  auto index = [&](int x, int y, int z) {  // periodic neighbours
    return static_cast<idx_t>(
        grid.index((x + cells[0]) % cells[0], (y + cells[1]) % cells[1], (z + cells[2]) % cells[2]));
  };
  std::vector<idx_t> xadj(1, 0), adjncy, adjwgt, vwgt(weight.size());
  for (std::size_t v = 0; v < weight.size(); ++v) vwgt[v] = static_cast<idx_t>(weight[v] + 1);
  for (int z = 0; z < cells[2]; ++z)
    for (int y = 0; y < cells[1]; ++y)
      for (int x = 0; x < cells[0]; ++x) {
        const idx_t self = index(x, y, z);
        const int step[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
        for (const auto& d : step) {
          const idx_t other = index(x + d[0], y + d[1], z + d[2]);
          if (other == self) continue;  // a single cell along this axis
          bool duplicate = false;       // two cells along an axis: both steps reach the same neighbour
          for (idx_t k = xadj.back(); k < static_cast<idx_t>(adjncy.size()); ++k) duplicate |= adjncy[k] == other;
          if (duplicate) continue;
          adjncy.push_back(other);
          adjwgt.push_back(vwgt[static_cast<std::size_t>(self)] + vwgt[static_cast<std::size_t>(other)]);
        }
        xadj.push_back(static_cast<idx_t>(adjncy.size()));
      }
  idx_t nvtxs = n, ncon = 1, nparts = parts, edgecut = 0;
  idx_t options[METIS_NOPTIONS];
  METIS_SetDefaultOptions(options);
  options[METIS_OPTION_SEED] = 1;
  options[METIS_OPTION_CONTIG] = 1;
  std::vector<idx_t> part(weight.size());
  const int status = METIS_PartGraphKway(&nvtxs, &ncon, xadj.data(), adjncy.data(), vwgt.data(), nullptr, adjwgt.data(),
                                         &nparts, nullptr, nullptr, options, &edgecut, part.data());
  if (status != METIS_OK) throw std::runtime_error("METIS_PartGraphKway failed with status " + std::to_string(status));
  return {part.begin(), part.end()};
}

}  // namespace rheodem::comm
