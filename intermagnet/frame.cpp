#include "intermagnet/frame.hpp"

#include <cmath>
#include <limits>
#include <numbers>

#include <fmt/format.h>

#include "core/enum_names.hpp"

namespace moura::iaga {

namespace {

constexpr double kArcMinute = std::numbers::pi / (180.0 * 60.0);

int index_of(const Header& h, std::string_view element) {
  for (int i = 0; i < h.layout.columns && i < 4; ++i)
    if (h.elements[static_cast<std::size_t>(i)] == element) return i;
  return -1;
}

}  // namespace

std::string_view to_string(Scalar s) {
  static constexpr std::array<std::string_view, 3> kNames{"", "F", "G"};
  return enum_name(kNames, s, "");
}

std::optional<Error> XyzConverter::make(const Header& h, DataType data_type, const std::string& file,
                                        XyzConverter& out) {
  XyzConverter c;
  const int x = index_of(h, "X"), y = index_of(h, "Y"), z = index_of(h, "Z");
  const int hh = index_of(h, "H"), d = index_of(h, "D"), e = index_of(h, "E"), i = index_of(h, "I");
  if (x >= 0 && y >= 0 && z >= 0) {
    c.kind_ = Kind::xyz, c.a_ = x, c.b_ = y, c.c_ = z, c.native_ = "XYZ";
  } else if (hh >= 0 && d >= 0 && z >= 0) {
    c.kind_ = Kind::hdz, c.a_ = hh, c.b_ = d, c.c_ = z, c.native_ = "HDZ";
  } else if (hh >= 0 && e >= 0 && z >= 0) {
    c.kind_ = Kind::hez, c.a_ = hh, c.b_ = e, c.c_ = z, c.native_ = "HEZ";
  } else if (d >= 0 && hh >= 0 && i >= 0) {
    c.kind_ = Kind::dhi, c.a_ = hh, c.b_ = d, c.c_ = i, c.native_ = "DHI";
  } else {
    return Error{file, 0, 0, "Reported",
                 fmt::format("elements '{}' cannot be converted to X Y Z (need XYZ, HDZ, DHZ, HEZ or DHI)",
                             h.reported())};
  }
  const int f = index_of(h, "F"), s = index_of(h, "S"), g = index_of(h, "G");
  if (f >= 0)
    c.s_ = f, c.scalar_ = Scalar::f;
  else if (s >= 0)
    c.s_ = s, c.scalar_ = Scalar::f;  // S: an independent scalar measurement of F
  else if (g >= 0)
    c.s_ = g, c.scalar_ = Scalar::g;
  else
    c.s_ = -1, c.scalar_ = Scalar::none;
  if (data_type == DataType::variation)
    if (auto decbas = h.decbas_tenth_arcmin()) c.d0_ = *decbas / 10.0 * kArcMinute;
  out = c;
  return std::nullopt;
}

XyzSample XyzConverter::convert(const Record& r) const {
  XyzSample o;
  o.time = r.time;
  const double a = r.value[static_cast<std::size_t>(a_)];
  const double b = r.value[static_cast<std::size_t>(b_)];
  const double c = r.value[static_cast<std::size_t>(c_)];
  switch (kind_) {
    case Kind::xyz:
      o.x = a, o.y = b, o.z = c;
      break;
    case Kind::hdz: {
      if (d0_ != 0) {
        // Variation data with a baseline: USGS publishes h d Z, h along the variometer's fixed axis
        // (turned by D0) and d = atan(e/h) (geomag-algorithms, its XYZ.md): e = h tan d, then the
        // fixed frame turned by D0. This is H = h / cos d at D = D0 + d, not H = h.
        const double e = a * std::tan(b * kArcMinute);
        const double cs = std::cos(d0_), sn = std::sin(d0_);
        o.x = a * cs - e * sn, o.y = a * sn + e * cs, o.z = c;
      } else {
        const double dec = b * kArcMinute;
        o.x = a * std::cos(dec), o.y = a * std::sin(dec), o.z = c;
      }
      break;
    }
    case Kind::hez: {
      const double cs = std::cos(d0_), sn = std::sin(d0_);
      o.x = a * cs - b * sn, o.y = a * sn + b * cs, o.z = c;
      break;
    }
    case Kind::dhi: {
      const double dec = d0_ + b * kArcMinute;
      o.x = a * std::cos(dec), o.y = a * std::sin(dec), o.z = a * std::tan(c * kArcMinute);
      break;
    }
  }
  o.s = s_ >= 0 ? r.value[static_cast<std::size_t>(s_)] : std::numeric_limits<double>::quiet_NaN();
  return o;
}

void XyzConverter::convert(std::span<const Record> in, std::vector<XyzSample>& out) const {
  out.reserve(out.size() + in.size());
  if (kind_ == Kind::xyz) {
    // The common case, a copy: kept free of the per-record switch.
    const auto a = static_cast<std::size_t>(a_), b = static_cast<std::size_t>(b_),
               c = static_cast<std::size_t>(c_);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (const Record& r : in)
      out.push_back(XyzSample{r.time, r.value[a], r.value[b], r.value[c],
                              s_ >= 0 ? r.value[static_cast<std::size_t>(s_)] : nan});
    return;
  }
  for (const Record& r : in)
    out.push_back(convert(r));
}

Provenance provenance_of(const File& file) {
  Provenance p;
  p.observatory = file.header.iaga_code();
  p.data_type = file.data_type();
  p.interval_s = file.interval_s();
  const std::string src = file.header.field("Source of Data");
  p.source = src.empty() ? file.path : src + " (" + file.path + ")";
  return p;
}

}  // namespace moura::iaga
