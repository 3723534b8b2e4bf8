#include "fusion/calibrated_sample.hpp"

#include <cmath>

#include "fusion/number_text.hpp"

namespace moura {

namespace {

char* put(char* p, double v, int decimals) {
  *p++ = ',';
  return std::isfinite(v) ? write_fixed(p, v, decimals, false) : p;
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
      p = put(p, v, 3);
  for (double v : s.gradient)
    p = put(p, v, 3);
  p = put(p, s.h1, 3);
  p = put(p, s.f1, 3);
  p = put(p, s.h2, 3);
  p = put(p, s.f2, 3);
  p = put(p, s.tmp1, 3);
  p = put(p, s.tmp2, 3);
  p = put(p, s.alpha_deg, 4);
  p = put(p, s.beta_deg, 4);
  p = put(p, s.g, 5);
  *p++ = ',';
  p = std::to_chars(p, p + 12, s.flags).ptr;
  *p++ = '\n';
  out.append(buf, p);
}

}  // namespace moura
