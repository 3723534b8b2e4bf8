#include "fusion/calibrated_sample.hpp"

#include <cmath>

#include "fusion/number_text.hpp"

namespace moura {

namespace {

void put(std::string& out, double v, int decimals) {
  out += ',';
  if (std::isfinite(v)) append_fixed(out, v, decimals);
}

}  // namespace

void append_calibrated_csv(std::string& out, const CalibratedSample& s) {
  append_iso8601(out, s.time);
  out += ',';
  append_integer(out, s.seq);
  for (const Vector3& b : s.b)
    for (double v : b)
      put(out, v, 3);
  for (double v : s.gradient)
    put(out, v, 3);
  put(out, s.h1, 3);
  put(out, s.f1, 3);
  put(out, s.h2, 3);
  put(out, s.f2, 3);
  put(out, s.tmp1, 3);
  put(out, s.tmp2, 3);
  put(out, s.alpha_deg, 4);
  put(out, s.beta_deg, 4);
  put(out, s.g, 5);
  out += ',';
  append_integer(out, s.flags);
  out += '\n';
}

}  // namespace moura
