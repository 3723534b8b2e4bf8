// Conversion of any IAGA-2002 orientation to one frame: X Y Z (geographic north, east, down, nT)
// plus the scalar element, F or G (ΔF). G is kept as G: it is a difference, never a total field.
#pragma once

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/time.hpp"
#include "intermagnet/iaga2002.hpp"

namespace moura::iaga {

// What the fourth value of an XYZ sample is.
enum class Scalar { none, f, g };
std::string_view to_string(Scalar s);

struct XyzSample {
  TimeNs time = 0;
  double x, y, z;  // nT; NaN where absent
  double s;        // F or G (see Scalar), nT; NaN where absent
};

// Where a series came from: kept with every converted series.
struct Provenance {
  std::string observatory;  // IAGA code
  DataType data_type = DataType::unknown;
  double interval_s = 0;
  std::string source;  // `Source of Data`, and the file it was read from
};

// The conversion of one file's native elements, chosen from its header.
//  XYZ: as they are.  HDZ / DHZ: X = H cos D, Y = H sin D (D in arc minutes).
//  HEZ: H and E (nT) are orthogonal horizontal components of a frame turned by the baseline
//       declination D0: X = H cos D0 − E sin D0, Y = H sin D0 + E cos D0.
//  DHI: X = H cos D, Y = H sin D, Z = H tan I (D and I in arc minutes).
// Variation data with a DECBAS comment (USGS practice) carry D0 = DECBAS/10 arc minutes and are
// h d Z: h along the variometer's fixed axis, d = atan(e/h) relative to D0. So e = h tan d and then
// HEZ with D0 — which is D = D0 + d with H = h / cos d (geomag-algorithms treats USGS variation data
// the same way). Other data types take D as absolute.
class XyzConverter {
 public:
  // Error (with the file's name) when the elements cannot be put in X Y Z (UVW, indices).
  static std::optional<Error> make(const Header& header, DataType data_type, const std::string& file,
                                   XyzConverter& out);

  Scalar scalar() const { return scalar_; }
  // The native frame, for messages: "XYZ", "HDZ", ...
  const std::string& native() const { return native_; }
  double baseline_declination_rad() const { return d0_; }

  XyzSample convert(const Record& r) const;
  void convert(std::span<const Record> in, std::vector<XyzSample>& out) const;

 private:
  enum class Kind { xyz, hdz, hez, dhi } kind_ = Kind::xyz;
  int a_ = 0, b_ = 1, c_ = 2, s_ = 3;  // indices of (X|H|D), (Y|D|E|H), (Z|I), scalar
  Scalar scalar_ = Scalar::none;
  double d0_ = 0;  // baseline declination, rad
  std::string native_;
};

Provenance provenance_of(const File& file);

}  // namespace moura::iaga
