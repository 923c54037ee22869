#include "vbif/continuation/mdbm.h"

#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

constexpr int kMaxDim = 10;
constexpr int kMaxRefinements = 30;
// Candidate selection fits at most this many cells of a group (large groups
// mean a non-isolated root set, where one candidate is all MDBM promises).
constexpr std::size_t kMaxScoredCells = 256;
constexpr std::uint64_t kUndefinedBit = std::uint64_t{1} << 63;

using Clock = std::chrono::steady_clock;

// A node's sign mask (bits 0..2n-1, n <= kMaxDim, and kUndefinedBit) in the
// 32 bits of a hash-table payload, and back.
std::uint32_t PackMask(std::uint64_t mask) {
  return static_cast<std::uint32_t>(mask & 0x7FFFFFFFu) | ((mask & kUndefinedBit) ? 0x80000000u : 0u);
}
std::uint64_t UnpackMask(std::uint32_t packed) {
  return (packed & 0x7FFFFFFFu) | ((packed & 0x80000000u) ? kUndefinedBit : 0);
}
static_assert(2 * kMaxDim < 31, "sign masks must fit a 32-bit payload");

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Open-addressing hash map from a 64-bit key to a 32-bit slot and a 32-bit
// payload (linear probing, power-of-two capacity, Fibonacci hashing). Key,
// slot and payload share one 16-byte entry, so a lookup touches one cache
// line and a cache line holds four entries. No allocation per insertion.
class KeyTable {
 public:
  struct Entry {
    std::uint64_t key;
    std::int32_t slot;
    std::uint32_t payload;
  };

  explicit KeyTable(std::size_t expected = 1024) { Rehash(Capacity(expected)); }

  // The slot stored for key, or -1.
  std::int64_t Find(std::uint64_t key) const {
    const Entry* e = FindEntry(key);
    return e ? e->slot : -1;
  }

  // The entry stored for key, or nullptr.
  const Entry* FindEntry(std::uint64_t key) const {
    for (std::size_t i = Hash(key);; i = (i + 1) & mask_) {
      const Entry& e = entries_[i];
      if (e.key == key) return &e;
      if (e.key == kEmpty) return nullptr;
    }
  }

  // Hints the cache to load the bucket where a lookup of key starts (lookups
  // of a cell's sub-nodes are then overlapped instead of missing one by one).
  void Prefetch(std::uint64_t key) const { __builtin_prefetch(&entries_[Hash(key)]); }

  // Empties the table, keeping its storage unless it is far larger than
  // `expected` entries need.
  void Clear(std::size_t expected) {
    const std::size_t want = Capacity(expected);
    if (entries_.size() < want || entries_.size() > 256 * want) {
      entries_.clear();
      entries_.shrink_to_fit();
      Rehash(want);
      return;
    }
    std::memset(static_cast<void*>(entries_.data()), 0xFF, entries_.size() * sizeof(Entry));
    size_ = 0;
  }

  // Stores key -> (slot, payload); key must be absent.
  void Insert(std::uint64_t key, std::int64_t slot, std::uint32_t payload = 0) {
    if (slot > std::numeric_limits<std::int32_t>::max())
      throw std::length_error("MDBM: more than 2^31 grid nodes or cells");
    if (2 * (size_ + 1) > entries_.size()) Rehash(2 * entries_.size());
    std::size_t i = Hash(key);
    while (entries_[i].key != kEmpty) i = (i + 1) & mask_;
    entries_[i] = Entry{key, static_cast<std::int32_t>(slot), payload};
    ++size_;
  }

 private:
  // An empty entry is all one bits (Clear fills the table with memset).
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};

  static std::size_t Capacity(std::size_t expected) {
    std::size_t c = 16;
    while (c < 2 * expected) c *= 2;
    return c;
  }
  std::size_t Hash(std::uint64_t key) const {
    return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_);
  }
  void Rehash(std::size_t capacity) {
    std::vector<Entry> old(capacity, Entry{kEmpty, -1, ~std::uint32_t{0}});
    old.swap(entries_);
    mask_ = capacity - 1;
    shift_ = 64;
    for (std::size_t c = capacity; c > 1; c /= 2) --shift_;
    size_ = 0;
    for (const Entry& e : old)
      if (e.key != kEmpty) Insert(e.key, e.slot, e.payload);
  }

  std::vector<Entry> entries_;
  std::size_t mask_ = 0;
  int shift_ = 64;
  std::size_t size_ = 0;
};

// The node cache of an MDBM run: node values, sign masks and the hash table
// of the refined nodes. Workspaces are kept in a process-wide pool between
// runs (their storage is reused, so repeated searches, also on threads that
// are created for each batch of searches, do not fault in fresh pages each
// time); each run leases one, so concurrent and nested runs get their own.
struct MdbmWorkspace {
  std::vector<double> values;
  std::vector<std::uint64_t> masks;
  KeyTable table{4096};
};

class WorkspaceLease {
 public:
  WorkspaceLease() {
    std::lock_guard<std::mutex> lock(Mutex());
    auto& pool = Pool();
    if (!pool.empty()) {
      ws_ = std::move(pool.back());
      pool.pop_back();
    }
    if (!ws_) ws_ = std::make_unique<MdbmWorkspace>();
  }
  ~WorkspaceLease() {
    std::lock_guard<std::mutex> lock(Mutex());
    Pool().push_back(std::move(ws_));
  }
  WorkspaceLease(const WorkspaceLease&) = delete;
  WorkspaceLease& operator=(const WorkspaceLease&) = delete;
  MdbmWorkspace* get() { return ws_.get(); }

 private:
  static std::mutex& Mutex() {
    static std::mutex m;
    return m;
  }
  static std::vector<std::unique_ptr<MdbmWorkspace>>& Pool() {
    static auto* pool = new std::vector<std::unique_ptr<MdbmWorkspace>>();  // never destroyed
    return *pool;
  }
  std::unique_ptr<MdbmWorkspace> ws_;
};

// Grid, node cache and cells of one MDBM run. Coordinates are integers on the
// finest grid (level `refinements`): finest cells per dimension m_[d] =
// (grid_points[d] - 1) * 2^k, node d-coordinates 0..m_[d]. A node's key is its
// mixed-radix index; level-0 nodes (all coordinates multiples of 2^k) live in
// a dense array (slots 0..dense_count_-1), finer ones behind the hash table.
class MdbmGrid {
 public:
  MdbmGrid(const MdbmFunction& f, const MdbmOptions& o, MdbmWorkspace* ws)
      : f_(f),
        n_(static_cast<int>(o.lower.size())),
        k_(o.refinements),
        values_(ws->values),
        masks_(ws->masks),
        table_(ws->table) {
    table_.Clear(4096);
    n0_.resize(n_);
    m_.resize(n_);
    stride_.resize(n_);
    dense_stride_.resize(n_);
    lower_ = o.lower;
    upper_ = o.upper;
    std::uint64_t stride = 1;
    std::int64_t dense = 1;
    for (int d = 0; d < n_; ++d) {
      n0_[d] = o.grid_points.size() == 1 ? o.grid_points[0] : o.grid_points[d];
      m_[d] = static_cast<std::int64_t>(n0_[d] - 1) << k_;
      stride_[d] = stride;
      stride *= static_cast<std::uint64_t>(m_[d] + 1);
      dense_stride_[d] = dense;
      dense *= n0_[d];
    }
    dense_count_ = dense;
    full_mask_ = (std::uint64_t{1} << (2 * n_)) - 1;
    // The node coordinates of every finest-grid index, one formula for a node
    // at every level (exact at both ends of the box).
    axis_.resize(n_);
    for (int d = 0; d < n_; ++d) {
      axis_[d].resize(static_cast<std::size_t>(m_[d] + 1));
      for (std::int64_t i = 0; i <= m_[d]; ++i) {
        const double t = static_cast<double>(i) / static_cast<double>(m_[d]);
        axis_[d][static_cast<std::size_t>(i)] = (1.0 - t) * lower_[d] + t * upper_[d];
      }
    }
    x_.resize(n_);
    num_corners_ = 1 << n_;
  }

  int n() const { return n_; }
  std::int64_t dense_count() const { return dense_count_; }
  const MdbmDiagnostics& diag() const { return diag_; }
  MdbmDiagnostics& diag() { return diag_; }

  // Evaluates level 0 and returns its kept cells (lower-corner coordinates,
  // n per cell, at the finest scale).
  std::vector<std::int32_t> Level0() {
    values_.assign(static_cast<std::size_t>(dense_count_) * n_, 0.0);
    masks_.assign(static_cast<std::size_t>(dense_count_), 0);
    std::vector<std::int32_t> coords(n_, 0);
    for (std::int64_t idx = 0; idx < dense_count_; ++idx) {
      for (int d = 0; d < n_; ++d) x_[d] = Axis(d, static_cast<std::int64_t>(coords[d]) << k_);
      Evaluate(idx);
      for (int d = 0; d < n_ && ++coords[d] == n0_[d]; ++d) coords[d] = 0;
    }
    // Cells: lower corners with coords[d] < n0_[d] - 1.
    std::vector<std::int64_t> corner_delta(num_corners_, 0);
    for (int c = 0; c < num_corners_; ++c)
      for (int d = 0; d < n_; ++d)
        if (c >> d & 1) corner_delta[c] += dense_stride_[d];
    std::vector<std::int32_t> kept;
    std::fill(coords.begin(), coords.end(), 0);
    bool any_cells = true;
    for (int d = 0; d < n_; ++d) any_cells = any_cells && n0_[d] >= 2;
    while (any_cells) {
      std::int64_t base = 0;
      for (int d = 0; d < n_; ++d) base += coords[d] * dense_stride_[d];
      std::uint64_t acc = 0;
      for (int c = 0; c < num_corners_; ++c) acc |= masks_[base + corner_delta[c]];
      if (Keep(acc)) {
        for (int d = 0; d < n_; ++d) kept.push_back(coords[d] << k_);
      }
      int d = 0;
      for (; d < n_ && ++coords[d] == n0_[d] - 1; ++d) coords[d] = 0;
      if (d == n_) break;
    }
    return kept;
  }

  // Halves the cells of level `level` (size 2^(k-level)) into *kept. Returns
  // false, early, once more than max_cells children are kept or more than
  // max_evaluations evaluations are made.
  bool Refine(const std::vector<std::int32_t>& cells, int level, std::int64_t max_cells,
              std::int64_t max_evaluations, std::vector<std::int32_t>* kept) {
    const std::int32_t half = std::int32_t{1} << (k_ - level - 1);
    int num_sub = 1;
    for (int d = 0; d < n_; ++d) num_sub *= 3;
    // child b, corner c -> sub-node index sum_d (b_d + c_d) 3^d.
    if (child_corner_.empty()) {
      child_corner_.resize(static_cast<std::size_t>(num_corners_) * num_corners_);
      for (int b = 0; b < num_corners_; ++b)
        for (int c = 0; c < num_corners_; ++c) {
          int idx = 0, p3 = 1;
          for (int d = 0; d < n_; ++d, p3 *= 3) idx += ((b >> d & 1) + (c >> d & 1)) * p3;
          child_corner_[b * num_corners_ + c] = idx;
        }
    }
    std::vector<std::uint64_t> sub_mask(num_sub);
    // Sub-node j of a cell: digits (0, 1, 2) per dimension, key offset from
    // the cell's lower corner.
    std::vector<std::int32_t> sub_digit(static_cast<std::size_t>(num_sub) * n_);
    std::vector<std::uint64_t> sub_key(num_sub);
    {
      std::vector<std::int32_t> digit(n_, 0);
      for (int j = 0; j < num_sub; ++j) {
        std::uint64_t key = 0;
        for (int d = 0; d < n_; ++d) {
          sub_digit[j * n_ + d] = digit[d];
          key += static_cast<std::uint64_t>(digit[d] * half) * stride_[d];
        }
        sub_key[j] = key;
        for (int d = 0; d < n_ && ++digit[d] == 3; ++d) digit[d] = 0;
      }
    }
    const std::int32_t low = (std::int32_t{1} << k_) - 1;
    std::vector<std::int32_t> node(n_);
    // on_level0[3 d + digit]: the sub-node coordinate in dimension d is on the
    // level-0 grid.
    std::vector<char> on_level0(3 * n_);
    // is_level0[j]: sub-node j of the current cell is a level-0 node.
    std::vector<char> is_level0(num_sub);
    kept->clear();
    const std::size_t num_cells = cells.size() / n_;
    for (std::size_t cell = 0; cell < num_cells; ++cell) {
      const std::int32_t* lo = &cells[cell * n_];
      const std::uint64_t base = Key(lo);
      for (int d = 0; d < n_; ++d)
        for (int t = 0; t < 3; ++t) on_level0[3 * d + t] = ((lo[d] + t * half) & low) == 0;
      // First pass: classify the sub-nodes and prefetch the hash buckets of
      // the others, so that their cache misses overlap.
      for (int j = 0; j < num_sub; ++j) {
        const std::int32_t* dj = &sub_digit[j * n_];
        bool level0 = true;
        for (int d = 0; d < n_ && level0; ++d) level0 = on_level0[3 * d + dj[d]];
        is_level0[j] = level0;
        if (!level0) table_.Prefetch(base + sub_key[j]);
      }
      for (int j = 0; j < num_sub; ++j) {
        const std::int32_t* dj = &sub_digit[j * n_];
        if (is_level0[j]) {
          for (int d = 0; d < n_; ++d) node[d] = lo[d] + dj[d] * half;
          sub_mask[j] = masks_[DenseIndex(node.data())];
          continue;
        }
        const std::uint64_t key = base + sub_key[j];
        const KeyTable::Entry* e = table_.FindEntry(key);
        if (e) {
          sub_mask[j] = UnpackMask(e->payload);
          continue;
        }
        for (int d = 0; d < n_; ++d) node[d] = lo[d] + dj[d] * half;
        const std::int64_t slot = static_cast<std::int64_t>(masks_.size());
        masks_.push_back(0);
        values_.resize(values_.size() + n_);
        for (int d = 0; d < n_; ++d) x_[d] = Axis(d, node[d]);
        Evaluate(slot);
        table_.Insert(key, slot, PackMask(masks_[slot]));
        sub_mask[j] = masks_[slot];
      }
      for (int b = 0; b < num_corners_; ++b) {
        std::uint64_t acc = 0;
        const int* cc = &child_corner_[b * num_corners_];
        for (int c = 0; c < num_corners_; ++c) acc |= sub_mask[cc[c]];
        if (Keep(acc)) {
          for (int d = 0; d < n_; ++d) kept->push_back(lo[d] + ((b >> d & 1) ? half : 0));
        }
      }
      if (static_cast<std::int64_t>(kept->size() / n_) > max_cells ||
          diag_.function_evaluations > max_evaluations)
        return false;
    }
    return true;
  }

  // Slot of an already evaluated node.
  std::int64_t FindSlot(const std::int32_t* coords) const {
    if (IsLevel0(coords)) return DenseIndex(coords);
    return table_.Find(Key(coords));
  }
  const double* Values(std::int64_t slot) const { return &values_[slot * n_]; }
  bool Defined(std::int64_t slot) const { return (masks_[slot] & kUndefinedBit) == 0; }
  // Coordinate d of finest-grid index i: exact at both ends of the box, and
  // one formula for a node at every level.
  double Axis(int d, std::int64_t i) const { return axis_[d][static_cast<std::size_t>(i)]; }
  std::uint64_t Key(const std::int32_t* coords) const {
    std::uint64_t key = 0;
    for (int d = 0; d < n_; ++d) key += static_cast<std::uint64_t>(coords[d]) * stride_[d];
    return key;
  }

 private:
  bool Keep(std::uint64_t acc) {
    if ((acc & full_mask_) != full_mask_) return false;
    if (acc & kUndefinedBit) ++diag_.cells_with_undefined_corners;
    return true;
  }

  bool IsLevel0(const std::int32_t* coords) const {
    const std::int32_t low = (std::int32_t{1} << k_) - 1;
    for (int d = 0; d < n_; ++d)
      if (coords[d] & low) return false;
    return true;
  }
  std::int64_t DenseIndex(const std::int32_t* coords) const {
    std::int64_t idx = 0;
    for (int d = 0; d < n_; ++d)
      idx += static_cast<std::int64_t>(coords[d] >> k_) * dense_stride_[d];
    return idx;
  }

  // f at x_ into the slot's values and sign mask: bit j if f_j >= 0, bit n+j
  // if f_j <= 0 (a zero sets both); undefined or non-finite: only kUndefinedBit.
  void Evaluate(std::int64_t slot) {
    ++diag_.function_evaluations;
    Eigen::Map<Eigen::VectorXd> fv(&values_[slot * n_], n_);
    bool ok = f_(x_, fv);
    std::uint64_t mask = 0;
    for (int j = 0; ok && j < n_; ++j) {
      const double v = fv[j];
      if (!std::isfinite(v)) ok = false;
      if (v >= 0.0) mask |= std::uint64_t{1} << j;
      if (v <= 0.0) mask |= std::uint64_t{1} << (n_ + j);
    }
    if (!ok) {
      mask = kUndefinedBit;
      ++diag_.undefined_evaluations;
    }
    masks_[slot] = mask;
  }

  const MdbmFunction& f_;
  int n_, k_;
  int num_corners_ = 0;
  std::vector<std::int64_t> n0_, m_, dense_stride_;
  std::vector<std::uint64_t> stride_;
  Eigen::VectorXd lower_, upper_;
  std::int64_t dense_count_ = 0;
  std::uint64_t full_mask_ = 0;
  std::vector<double>& values_;
  std::vector<std::uint64_t>& masks_;
  KeyTable& table_;
  Eigen::VectorXd x_;
  std::vector<int> child_corner_;
  std::vector<std::vector<double>> axis_;
  MdbmDiagnostics diag_;
};

// Union-find over cell indices.
int FindRoot(std::vector<int>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

// Groups of touching finest cells, each listed in cell order, groups ordered
// by their first cell. Equal grid-aligned cells touch (by a face, edge or
// corner) iff they share a corner node, so cells are joined through their
// 2^n corners (not their 3^n - 1 neighbours).
std::vector<std::vector<int>> GroupCells(const MdbmGrid& grid,
                                         const std::vector<std::int32_t>& cells) {
  const int n = grid.n();
  const int num_cells = static_cast<int>(cells.size() / n);
  const int num_corners = 1 << n;
  std::vector<std::uint64_t> corner_delta(num_corners, 0);
  {
    std::vector<std::int32_t> unit(n);
    for (int c = 0; c < num_corners; ++c) {
      for (int d = 0; d < n; ++d) unit[d] = c >> d & 1;
      corner_delta[c] = grid.Key(unit.data());
    }
  }
  KeyTable owner(static_cast<std::size_t>(num_cells) * 2);  // node key -> first cell
  std::vector<int> parent(num_cells);
  std::iota(parent.begin(), parent.end(), 0);
  for (int i = 0; i < num_cells; ++i) {
    const std::uint64_t base = grid.Key(&cells[i * n]);
    for (int c = 0; c < num_corners; ++c) {
      const std::uint64_t key = base + corner_delta[c];
      const std::int64_t other = owner.Find(key);
      if (other < 0) {
        owner.Insert(key, i);
      } else {
        const int a = FindRoot(parent, i), b = FindRoot(parent, static_cast<int>(other));
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
      }
    }
  }
  std::vector<std::vector<int>> groups;
  std::vector<int> group_of(num_cells, -1);
  for (int i = 0; i < num_cells; ++i) {
    const int r = FindRoot(parent, i);
    if (group_of[r] < 0) {
      group_of[r] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    groups[group_of[r]].push_back(i);
  }
  return groups;
}

// Zero of the least-squares affine fit f ~ a0 + A s over the defined corners,
// in the cell's local coordinates s in [-1, 1]^n. False if underdetermined or
// singular.
// Buffers of AffineZero reused across the cells of a run, and the QR
// factorisation of the design matrix with every corner defined (the same for
// every such cell; computed once, the same arithmetic as a fresh one).
struct AffineScratch {
  explicit AffineScratch(int n)
      : node(n), design(1 << n, n + 1), values(1 << n, n), coef(n + 1, n), a0(n), a(n, n) {}
  std::vector<std::int32_t> node;
  Eigen::MatrixXd design, values, coef;
  Eigen::VectorXd a0;
  Eigen::MatrixXd a;
  bool full_qr_ready = false;
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> full_qr, qr;
  Eigen::PartialPivLU<Eigen::MatrixXd> lu;
};

bool AffineZero(const MdbmGrid& grid, const std::int32_t* lo, AffineScratch* w,
                Eigen::VectorXd* s) {
  const int n = grid.n();
  const int num_corners = 1 << n;
  std::vector<std::int32_t>& node = w->node;
  Eigen::MatrixXd& design = w->design;
  Eigen::MatrixXd& values = w->values;
  int rows = 0;
  for (int c = 0; c < num_corners; ++c) {
    for (int d = 0; d < n; ++d) node[d] = lo[d] + (c >> d & 1);
    const std::int64_t slot = grid.FindSlot(node.data());
    if (slot < 0 || !grid.Defined(slot)) continue;
    design(rows, 0) = 1.0;
    for (int d = 0; d < n; ++d) design(rows, d + 1) = (c >> d & 1) ? 1.0 : -1.0;
    values.row(rows) = Eigen::Map<const Eigen::RowVectorXd>(grid.Values(slot), n);
    ++rows;
  }
  if (rows < n + 1) return false;
  const bool full = rows == num_corners;
  if (full && !w->full_qr_ready) {
    w->full_qr.compute(design);
    w->full_qr_ready = true;
  }
  if (!full) w->qr.compute(design.topRows(rows));
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr = full ? w->full_qr : w->qr;
  if (qr.rank() < n + 1) return false;
  Eigen::MatrixXd& coef = w->coef;
  coef = qr.solve(values.topRows(rows));  // (n+1) x n
  w->a0 = coef.row(0).transpose();
  w->a = coef.bottomRows(n).transpose();  // df/ds
  Eigen::PartialPivLU<Eigen::MatrixXd>& lu = w->lu;
  lu.compute(w->a);
  if (!(lu.matrixLU().diagonal().cwiseAbs().minCoeff() > 0.0) || !(lu.rcond() > 1e-12))
    return false;
  *s = lu.solve(-w->a0);
  return s->allFinite();
}

void ThrowIfInvalid(const MdbmOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
}

bool LexLess(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (a[i] != b[i]) return a[i] < b[i];
  return false;
}

}  // namespace

const char* ToString(MdbmStatus status) {
  switch (status) {
    case MdbmStatus::kOk:
      return "ok";
    case MdbmStatus::kTooManyCells:
      return "too_many_cells";
  }
  return "unknown";
}

bool MdbmOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "MdbmOptions." + msg;
    return false;
  };
  const Eigen::Index n = lower.size();
  if (n == 0) return fail("lower is empty: the box needs at least one dimension");
  if (upper.size() != n)
    return fail("upper has size " + std::to_string(upper.size()) + " but lower has size " +
                std::to_string(n));
  if (n > kMaxDim)
    return fail("lower has size " + std::to_string(n) + ": MDBM supports 1 to " +
                std::to_string(kMaxDim) + " dimensions");
  for (Eigen::Index d = 0; d < n; ++d) {
    std::ostringstream os;
    os.precision(17);
    if (!std::isfinite(lower[d]) || !std::isfinite(upper[d])) {
      os << "lower/upper: box dimension " << d << " is not finite (lower[" << d
         << "] = " << lower[d] << ", upper[" << d << "] = " << upper[d] << ")";
      return fail(os.str());
    }
    if (!(lower[d] < upper[d])) {
      os << "lower/upper: box dimension " << d << " is empty (lower[" << d << "] = " << lower[d]
         << " is not below upper[" << d << "] = " << upper[d] << ")";
      return fail(os.str());
    }
  }
  if (grid_points.size() != 1 && static_cast<Eigen::Index>(grid_points.size()) != n)
    return fail("grid_points has " + std::to_string(grid_points.size()) +
                " entries, expected 1 or " + std::to_string(n));
  for (std::size_t i = 0; i < grid_points.size(); ++i)
    if (grid_points[i] < 2)
      return fail("grid_points[" + std::to_string(i) + "] = " + std::to_string(grid_points[i]) +
                  " must be >= 2");
  if (refinements < 0 || refinements > kMaxRefinements)
    return fail("refinements must be in 0.." + std::to_string(kMaxRefinements));
  // Node keys are mixed-radix indices on the finest grid: they must fit 64
  // bits, and each coordinate 31 bits.
  std::uint64_t prod = 1;
  for (Eigen::Index d = 0; d < n; ++d) {
    const std::uint64_t m =
        static_cast<std::uint64_t>(grid_points.size() == 1 ? grid_points[0] : grid_points[d]) - 1;
    const std::uint64_t fine = m << refinements;  // m < 2^31, refinements <= 30: no overflow
    if (fine >= (std::uint64_t{1} << 31) - 1)
      return fail("refinements: the finest grid of dimension " + std::to_string(d) +
                  " has 2^31 or more cells");
    if (prod > (~std::uint64_t{0} >> 1) / (fine + 1))
      return fail("refinements: the finest grid has more than 2^63 nodes");
    prod *= fine + 1;
  }
  if (!(std::isfinite(dedup_tol) && dedup_tol >= 0.0))
    return fail("dedup_tol must be finite and >= 0");
  if (!(std::isfinite(outside_tol) && outside_tol >= 0.0))
    return fail("outside_tol must be finite and >= 0");
  if (max_cells < 1) return fail("max_cells must be >= 1");
  if (max_grid_nodes < 1) return fail("max_grid_nodes must be >= 1");
  if (max_evaluations < 1) return fail("max_evaluations must be >= 1");
  std::string newton_error;
  if (!newton.IsValid(&newton_error)) return fail("newton: " + newton_error);
  return true;
}

MdbmResult FindRootsMdbm(const MdbmFunction& f, const MdbmPolishFn& polish,
                         const MdbmOptions& options) {
  ThrowIfInvalid(options);
  if (!f) throw std::invalid_argument("FindRootsMdbm: f is empty");
  const auto t0 = Clock::now();
  const int n = static_cast<int>(options.lower.size());
  MdbmResult result;

  std::int64_t grid_nodes = 1;
  for (int d = 0; d < n; ++d) {
    const std::int64_t g =
        options.grid_points.size() == 1 ? options.grid_points[0] : options.grid_points[d];
    grid_nodes = grid_nodes > options.max_grid_nodes ? grid_nodes : grid_nodes * g;
  }
  if (grid_nodes > options.max_grid_nodes) {
    result.status = MdbmStatus::kTooManyCells;
    result.message = "the initial grid has more than max_grid_nodes = " +
                     std::to_string(options.max_grid_nodes) + " nodes";
    result.diagnostics.wall_time = Seconds(t0, Clock::now());
    return result;
  }

  // A pooled workspace (a different one if f itself runs MDBM).
  WorkspaceLease lease;
  MdbmGrid grid(f, options, lease.get());
  std::vector<std::int32_t> cells = grid.Level0(), next;
  auto& diag = grid.diag();
  diag.cells_per_level.push_back(static_cast<std::int64_t>(cells.size() / n));
  for (int level = 0;; ++level) {
    const std::int64_t kept = static_cast<std::int64_t>(cells.size() / n);
    std::string stop;
    if (kept > options.max_cells) {
      stop = "level " + std::to_string(level) +
             " kept more than max_cells = " + std::to_string(options.max_cells) + " cells";
    } else if (diag.function_evaluations > options.max_evaluations) {
      stop = "level " + std::to_string(level) +
             " needed more than max_evaluations = " + std::to_string(options.max_evaluations) +
             " evaluations";
    }
    if (!stop.empty()) {
      result.status = MdbmStatus::kTooManyCells;
      result.message = stop + " (is the root set not isolated, or f degenerate?)";
      result.diagnostics = diag;
      result.diagnostics.grid_time = Seconds(t0, Clock::now());
      result.diagnostics.wall_time = result.diagnostics.grid_time;
      return result;
    }
    if (level == options.refinements) break;
    grid.Refine(cells, level, options.max_cells, options.max_evaluations, &next);
    cells.swap(next);
    diag.cells_per_level.push_back(static_cast<std::int64_t>(cells.size() / n));
  }
  const auto t1 = Clock::now();
  diag.grid_time = Seconds(t0, t1);

  // One candidate per group of touching finest cells.
  const std::vector<std::vector<int>> groups = GroupCells(grid, cells);
  diag.candidates = static_cast<int>(groups.size());
  Eigen::VectorXd lo_x(n), hi_x(n), centre(n), s(n), best_s(n),
      width = options.upper - options.lower;
  std::vector<MdbmRoot> roots;
  Eigen::VectorXd fx(n);
  AffineScratch affine(n);
  for (const std::vector<int>& group : groups) {
    int best = group.front();
    double best_score = std::numeric_limits<double>::infinity();
    best_s.setZero();
    for (size_t gi = 0; gi < group.size() && gi < kMaxScoredCells; ++gi) {
      const int cell = group[gi];
      if (!AffineZero(grid, &cells[cell * n], &affine, &s)) continue;
      const double score = s.lpNorm<Eigen::Infinity>();
      if (score < best_score) {
        best_score = score;
        best = cell;
        best_s = s;
      }
    }
    const std::int32_t* lo = &cells[best * n];
    for (int d = 0; d < n; ++d) {
      lo_x[d] = grid.Axis(d, lo[d]);
      hi_x[d] = grid.Axis(d, lo[d] + 1);
    }
    centre = 0.5 * (lo_x + hi_x);
    const Eigen::VectorXd start =
        centre + (best_s.array().max(-1.0).min(1.0) * 0.5 * (hi_x - lo_x).array()).matrix();

    MdbmRoot root;
    root.cell_lower = lo_x;
    root.cell_upper = hi_x;
    root.group_size = static_cast<int>(group.size());
    if (!polish) {
      root.x = start;
      ++diag.candidate_evaluations;
      root.residual_norm = f(start, fx) && fx.allFinite() ? fx.lpNorm<Eigen::Infinity>()
                                                          : std::numeric_limits<double>::infinity();
      roots.push_back(std::move(root));
      continue;
    }
    NewtonResult nr = polish(start);
    diag.polish_evaluations += nr.function_evaluations;
    if (!nr.converged() && (start - centre).lpNorm<Eigen::Infinity>() > 0.0) {
      nr = polish(centre);  // second chance from the cell centre
      diag.polish_evaluations += nr.function_evaluations;
    }
    if (!nr.converged() || nr.x.size() != n || !nr.x.allFinite()) {
      ++diag.polish_failures;
      continue;
    }
    const Eigen::ArrayXd scaled = (nr.x - options.lower).array() / width.array();
    if (options.drop_outside_box && (scaled.minCoeff() < -options.outside_tol ||
                                     scaled.maxCoeff() > 1.0 + options.outside_tol)) {
      ++diag.outside_box;
      continue;
    }
    bool duplicate = false;
    for (const MdbmRoot& other : roots) {
      if ((((nr.x - other.x).array() / width.array()).abs().maxCoeff()) <= options.dedup_tol) {
        duplicate = true;
        break;
      }
    }
    if (duplicate) {
      ++diag.duplicates;
      continue;
    }
    root.x = nr.x;
    root.residual_norm = nr.residual_norm;
    root.newton_iterations = nr.iterations;
    root.polished = true;
    roots.push_back(std::move(root));
  }
  std::sort(roots.begin(), roots.end(),
            [](const MdbmRoot& a, const MdbmRoot& b) { return LexLess(a.x, b.x); });
  const auto t2 = Clock::now();
  diag.polish_time = Seconds(t1, t2);
  diag.wall_time = Seconds(t0, t2);
  result.roots = std::move(roots);
  result.diagnostics = diag;
  std::ostringstream os;
  os << result.roots.size() << " root(s) from " << diag.candidates << " candidate(s), "
     << diag.function_evaluations << " evaluations";
  result.message = os.str();
  return result;
}

MdbmResult FindRootsMdbm(const MdbmFunction& f, const ResidualFn& jacobian_residual,
                         const MdbmOptions& options) {
  ThrowIfInvalid(options);
  if (!jacobian_residual) throw std::invalid_argument("FindRootsMdbm: jacobian_residual is empty");
  const NewtonOptions newton = options.newton;
  const MdbmPolishFn polish = [&](const Eigen::VectorXd& x0) {
    return SolveNewton(jacobian_residual, x0, newton);
  };
  return FindRootsMdbm(f, polish, options);
}

MdbmResult FindRootsMdbm(const VectorField& field, const Eigen::VectorXd& p,
                         const MdbmOptions& options) {
  ThrowIfInvalid(options);
  if (p.size() != field.num_params())
    throw std::invalid_argument("FindRootsMdbm: p has size " + std::to_string(p.size()) +
                                ", the vector field has " + std::to_string(field.num_params()) +
                                " parameters");
  if (!p.allFinite()) throw std::invalid_argument("FindRootsMdbm: p is not finite");
  const int n = field.dim();
  if (options.lower.size() != n)
    throw std::invalid_argument(
        "FindRootsMdbm: the box has " + std::to_string(options.lower.size()) +
        " dimensions, the vector field has " + std::to_string(n) + " states");
  Eigen::VectorXd xv(n), fv(n);
  const MdbmFunction f = [&](Eigen::Ref<const Eigen::VectorXd> x, Eigen::Ref<Eigen::VectorXd> out) {
    xv = x;
    if (field.F(xv, p, &fv) != EvalStatus::kOk) return false;
    out = fv;
    return true;
  };
  const ResidualFn residual = [&](const Eigen::VectorXd& x, Eigen::VectorXd* out,
                                  Eigen::MatrixXd* jac) {
    return field.Jacobian(x, p, out, jac) == EvalStatus::kOk;
  };
  MdbmResult result = FindRootsMdbm(f, residual, options);
  Eigen::VectorXd f0(n);
  Eigen::MatrixXd jx(n, n);
  for (MdbmRoot& root : result.roots) {
    if (field.Jacobian(root.x, p, &f0, &jx) != EvalStatus::kOk || !jx.allFinite()) continue;
    root.eigenvalues = Eigen::EigenSolver<Eigen::MatrixXd>(jx, false).eigenvalues();
    root.num_unstable = static_cast<int>((root.eigenvalues.real().array() > 0.0).count());
  }
  return result;
}

}  // namespace vbif
