#include "fusion/calibrated_sample.hpp"

#include <cmath>

#include "core/number_text.hpp"

namespace moura {

namespace {

template <int D>
char* put(char* p, double v) {
  *p++ = ',';
  return std::isfinite(v) ? write_fixed<D>(p, v, false) : p;
}

}  // namespace

void append_calibrated_csv(std::string& out, const CalibratedSample& s) {
  append_iso8601(out, s.time);
  // The rest of the line is built in a local buffer and appended once: 20 numbers of at most 40
  // characters each fit.
  char buf[20 * 42 + 32];
  char* p = buf;
  *p++ = ',';
  p = std::to_chars(p, p + 12, s.seq).ptr;
  for (const Vector3& b : s.b)
    for (double v : b)
      p = put<3>(p, v);
  for (double v : s.gradient)
    p = put<3>(p, v);
  p = put<3>(p, s.h1);
  p = put<3>(p, s.f1);
  p = put<3>(p, s.h2);
  p = put<3>(p, s.f2);
  p = put<3>(p, s.tmp1);
  p = put<3>(p, s.tmp2);
  p = put<4>(p, s.alpha_deg);
  p = put<4>(p, s.beta_deg);
  p = put<5>(p, s.g);
  *p++ = ',';
  p = std::to_chars(p, p + 12, s.flags).ptr;
  *p++ = '\n';
  out.append(buf, p);
}

}  // namespace moura
