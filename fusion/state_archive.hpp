// Checkpoints of the fusion objects' dynamic state (Comparison::save_state()): what their serialize()
// members share. Each stateful class writes its own members with cereal, beside their declaration;
// what the configuration fixes (options, coefficients, window sizes, matrices made from the config)
// is not written: a checkpoint is restored into an object constructed from the same configuration.
// A container whose size the configuration fixes is written with its size and checked on load, so a
// checkpoint of another configuration is refused instead of read out of bounds.
#pragma once

#include <cstdint>
#include <string>

#include <Eigen/Core>
#include <cereal/cereal.hpp>
#include <cereal/types/array.hpp>
#include <cereal/types/deque.hpp>
#include <cereal/types/map.hpp>
#include <cereal/types/optional.hpp>
#include <cereal/types/string.hpp>
#include <cereal/types/vector.hpp>

namespace moura::state {

// A checkpoint that does not fit the object it is restored into.
struct Mismatch : cereal::Exception {
  explicit Mismatch(const std::string& what)
      : cereal::Exception("does not fit this configuration: " + what) {}
};

inline void require(bool ok, const char* what) {
  if (!ok) throw Mismatch(what);
}

// A sequence whose length the configuration fixes (a window, a per-axis vector of objects that
// have no default constructor): the length, then the elements in place.
template <class Archive, class Range>
void fixed_size(Archive& ar, Range& r, const char* what) {
  auto n = static_cast<std::uint64_t>(r.size());
  ar(n);
  require(n == r.size(), what);
  for (auto& e : r)
    ar(e);
}

}  // namespace moura::state

namespace cereal {

// Fixed-size Eigen matrices and vectors: the coefficients in storage order (the sizes are the type's).
template <class Archive, class Scalar, int Rows, int Cols, int Options, int MaxRows, int MaxCols>
requires(Rows > 0 &&
         Cols > 0) void serialize(Archive& ar,
                                  Eigen::Matrix<Scalar, Rows, Cols, Options, MaxRows, MaxCols>& m) {
  for (Eigen::Index i = 0; i < m.size(); ++i)
    ar(m.data()[i]);
}

}  // namespace cereal
