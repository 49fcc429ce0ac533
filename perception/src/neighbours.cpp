#include "neighbours.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "parallel.h"

namespace cell::perception {

namespace {

// Points binned into a dense array of x/y columns, each column's points sorted by z, with a copy
// of the points in that order so that candidate scans read contiguous memory.
struct ColumnGrid {
  ColumnGrid(const std::vector<Eigen::Vector3f>& pts, float r) {
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
    Eigen::Vector3f hi = -lo;
    for (const auto& p : pts) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    lo_x = lo.x();
    lo_y = lo.y();
    // Columns at least r wide, so a query needs only the 3 x 3 around its own; wider when the
    // cloud is spread far (a stray far point must not make the array huge).
    const double ex = static_cast<double>(hi.x() - lo.x()), ey = static_cast<double>(hi.y() - lo.y());
    const double limit = std::max<double>(4.0 * static_cast<double>(pts.size()), 1 << 16);
    double cell = std::max<double>(r, 1e-9);
    if ((ex / cell + 1) * (ey / cell + 1) > limit) cell = std::max(cell, std::sqrt((ex + cell) * (ey + cell) / limit));
    inv = static_cast<float>(1.0 / cell);
    nx = static_cast<int>(ex / cell) + 1;
    ny = static_cast<int>(ey / cell) + 1;
    start.assign(static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny) + 1, 0);
    std::vector<uint32_t> col(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) {
      col[i] = static_cast<uint32_t>(column(pts[i].x(), pts[i].y()));
      ++start[col[i] + 1];
    }
    std::partial_sum(start.begin(), start.end(), start.begin());
    order.resize(pts.size());
    std::vector<uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < pts.size(); ++i) order[fill[col[i]]++] = static_cast<int>(i);
    for (std::size_t c = 0; c + 1 < start.size(); ++c) {
      auto b = order.begin() + start[c], e = order.begin() + start[c + 1];
      if (e - b > 1)
        std::sort(b, e, [&](int a, int k) { return pts[a].z() < pts[k].z() || (pts[a].z() == pts[k].z() && a < k); });
    }
    sorted.resize(pts.size());
    for (std::size_t k = 0; k < order.size(); ++k) sorted[k] = pts[static_cast<std::size_t>(order[k])];
    // Cells: runs of a column within one band of height r (contiguous in the sorted order).
    for (std::size_t c = 0; c + 1 < start.size(); ++c) {
      for (std::size_t k = start[c]; k < start[c + 1];) {
        const float z0 = sorted[k].z();
        std::size_t e = k + 1;
        while (e < start[c + 1] && sorted[e].z() <= z0 + r) ++e;
        cells.push_back({static_cast<uint32_t>(c), static_cast<uint32_t>(k), static_cast<uint32_t>(e)});
        k = e;
      }
    }
  }

  int cellOf(float v, int n) const { return std::clamp(static_cast<int>(v * inv), 0, n - 1); }
  std::size_t column(float x, float y) const {
    return static_cast<std::size_t>(cellOf(x - lo_x, nx)) * static_cast<std::size_t>(ny) +
           static_cast<std::size_t>(cellOf(y - lo_y, ny));
  }
  // The range of column c's sorted points with z in [z0, z1].
  std::pair<uint32_t, uint32_t> zRange(std::size_t c, float z0, float z1) const {
    const auto zless = [](const Eigen::Vector3f& p, float z) { return p.z() < z; };
    const auto zgreater = [](float z, const Eigen::Vector3f& p) { return z < p.z(); };
    const auto b = sorted.begin() + start[c], e = sorted.begin() + start[c + 1];
    const auto lo = std::lower_bound(b, e, z0, zless);
    const auto hi = std::upper_bound(lo, e, z1, zgreater);
    return {static_cast<uint32_t>(lo - sorted.begin()), static_cast<uint32_t>(hi - sorted.begin())};
  }

  struct Cell {
    uint32_t column, begin, end;
  };
  float lo_x = 0, lo_y = 0, inv = 1;
  int nx = 1, ny = 1;
  std::vector<uint32_t> start;
  std::vector<int> order;
  std::vector<Eigen::Vector3f> sorted;
  std::vector<Cell> cells;
};

}  // namespace

NeighbourLists radiusNeighbours(const std::vector<Eigen::Vector3f>& pts, float r) {
  NeighbourLists out;
  out.radius = r;
  out.first.assign(pts.size(), nullptr);
  out.count.assign(pts.size(), 0);
  if (pts.empty()) return out;
  const ColumnGrid grid(pts, r);
  const float r2 = r * r;
  // Blocks of whole cells, one per task. A row is first recorded as its offset in the block.
  out.blocks.resize(chunkCount(grid.cells.size() * 16));
  const std::size_t tasks = out.blocks.size();
  const std::size_t per = (grid.cells.size() + tasks - 1) / tasks;
  std::vector<std::size_t> at(pts.size(), 0);
  runTasks(tasks, [&](std::size_t t) {
    std::vector<Neighbour>& rows = out.blocks[t];
    const std::size_t cb = std::min(grid.cells.size(), t * per), ce = std::min(grid.cells.size(), cb + per);
    rows.reserve(pts.size() / tasks * 32);
    std::pair<uint32_t, uint32_t> ranges[9];
    for (std::size_t c = cb; c < ce; ++c) {
      const auto& cell = grid.cells[c];
      const float z0 = grid.sorted[cell.begin].z() - r, z1 = grid.sorted[cell.end - 1].z() + r;
      const int cx = static_cast<int>(cell.column / static_cast<uint32_t>(grid.ny));
      const int cy = static_cast<int>(cell.column % static_cast<uint32_t>(grid.ny));
      int nr = 0;
      for (int x = std::max(0, cx - 1); x <= std::min(grid.nx - 1, cx + 1); ++x)
        for (int y = std::max(0, cy - 1); y <= std::min(grid.ny - 1, cy + 1); ++y) {
          const auto rg = grid.zRange(static_cast<std::size_t>(x) * static_cast<std::size_t>(grid.ny) +
                                          static_cast<std::size_t>(y), z0, z1);
          if (rg.first < rg.second) ranges[nr++] = rg;
        }
      for (uint32_t k = cell.begin; k < cell.end; ++k) {
        const Eigen::Vector3f q = grid.sorted[k];
        const auto i = static_cast<std::size_t>(grid.order[k]);
        at[i] = rows.size();
        for (int g = 0; g < nr; ++g)
          for (uint32_t m = ranges[g].first; m < ranges[g].second; ++m) {
            const float d2 = (grid.sorted[m] - q).squaredNorm();
            if (d2 <= r2 && m != k) rows.push_back({grid.order[m], d2});
          }
        out.count[i] = static_cast<uint32_t>(rows.size() - at[i]);
      }
    }
    // The block no longer grows: offsets become pointers.
    for (std::size_t c = cb; c < ce; ++c)
      for (uint32_t k = grid.cells[c].begin; k < grid.cells[c].end; ++k) {
        const auto i = static_cast<std::size_t>(grid.order[k]);
        out.first[i] = rows.data() + at[i];
      }
  });
  return out;
}

std::vector<char> inlierMask(const NeighbourLists& nb, const OutlierConfig& cfg) {
  const std::size_t n = nb.size();
  const auto k = static_cast<std::size_t>(cfg.k);
  std::vector<float> mean_d(n, std::numeric_limits<float>::infinity());
  parallelFor(n, [&](std::size_t b, std::size_t e) {
    std::vector<float> best(k);  // the k smallest squared distances, ascending
    for (std::size_t i = b; i < e; ++i) {
      if (nb.count[i] < k) continue;  // isolated: an outlier
      std::size_t have = 0;
      for (const Neighbour& nn : nb[i]) {
        const float d = nn.d2;
        if (have == k && d >= best[k - 1]) continue;
        std::size_t at = have < k ? have++ : k - 1;
        while (at > 0 && best[at - 1] > d) {
          best[at] = best[at - 1];
          --at;
        }
        best[at] = d;
      }
      float s = 0;
      for (std::size_t q = 0; q < k; ++q) s += std::sqrt(best[q]);
      mean_d[i] = s / static_cast<float>(k);
    }
  });
  double sum = 0, sum2 = 0;
  std::size_t counted = 0;
  for (float m : mean_d) {
    if (std::isinf(m)) continue;
    sum += m;
    sum2 += static_cast<double>(m) * m;
    ++counted;
  }
  std::vector<char> keep(n, 0);
  if (counted == 0) return keep;
  const double mu = sum / static_cast<double>(counted);
  const double sigma = std::sqrt(std::max(0.0, sum2 / static_cast<double>(counted) - mu * mu));
  const float limit = static_cast<float>(mu + cfg.std_mul * sigma);
  for (std::size_t i = 0; i < n; ++i) keep[i] = mean_d[i] <= limit ? 1 : 0;
  return keep;
}

}  // namespace cell::perception
