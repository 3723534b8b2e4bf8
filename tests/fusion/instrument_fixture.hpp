// The paper's instrument built in code (Tables 5, 7, Table 11 fit, Eqs. 9, 14–15), for fusion tests that
// cannot read config/moura-qm.toml (the loader is in service/; tests/service/config_test.cpp checks that
// the shipped file holds these same values).
#pragma once

#include <cmath>

#include "fusion/instrument_config.hpp"

namespace moura::test {

inline Matrix3 paper_b_exp() {
  const double s = std::sqrt(2.0);
  const double b[3][3] = {{s / 2, 0.5, 0.5}, {-s / 2, 0.5, 0.5}, {0, -s / 2, s / 2}};  // Eq. 6
  const double r[3][3] = {{0.9995, -0.0309, 0}, {0.0309, 0.9995, 0}, {0, 0, 1}};       // Eq. 9, R_ε
  Matrix3 m{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k)
        m[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] += b[i][k] * r[k][j];
  return m;
}

inline TiltConfig paper_tilt() {
  TiltConfig t;
  t.mode = TiltConfig::Mode::accelerometer;
  t.fit = TiltConfig::Fit::linear;
  t.acc_to_box = paper_b_exp();
  t.alpha_linear = {0, 0.9179, 6.0237};             // Eq. 14
  t.beta_linear = {0, -1.0226, -20.1347};           // Eq. 15
  t.alpha_polynomial = {-0.0012, 0.8921, 6.5543};   // Eq. 16
  t.beta_polynomial = {0.0038, -0.8656, -20.3296};  // Eq. 17
  t.gravity_correction = {0.95179, -0.0053406, 0.00012757, 0, 0};
  return t;
}

inline InstrumentConfig paper_instrument() {
  InstrumentConfig c;
  c.name = "QM-MOURA";
  const double gain[6] = {0.910, 0.902, 0.832, 0.815, 0.807, 0.783};
  const double dgain[6] = {-0.00370, -0.00382, -0.00384, -0.00591, -0.00621, -0.00616};
  const double offset[6] = {764, -1130, 1582, 1107, -538, 1427};
  const double doffset[6] = {-0.0037, -0.00450, -0.00352, -0.00200, -0.00794, -0.0379};
  const double coil[3] = {0.855244, 0.880578, 0.832494};
  const double dcoil[3] = {-0.0034002, -0.0033428, -0.0030160};
  for (int s = 0; s < 2; ++s) {
    SensorConfig& sc = c.sensor[static_cast<std::size_t>(s)];
    sc.gain_reference_temperature_c = s == 0 ? 25.9 : 25.6;
    sc.offset_reference_temperature_c = s == 0 ? 18.13 : 19.21;
    sc.coil_reference_temperature_c = 25.9;
    for (int k = 0; k < 3; ++k) {
      const int i = 3 * s + k;
      sc.axis[static_cast<std::size_t>(k)] = {gain[i], dgain[i], offset[i], doffset[i], coil[k], dcoil[k]};
    }
    sc.geometry.kind = AxisGeometry::Kind::table7;
  }
  c.sensor[0].geometry.xy = {0.64, -0.997};
  c.sensor[0].geometry.xz = {7.3, -0.986};
  c.sensor[0].geometry.yz = {-0.42, 1.005};
  c.sensor[1].geometry.xy = {1.76, -0.997};
  c.sensor[1].geometry.xz = {-5.3, 0.973};
  c.sensor[1].geometry.yz = {1.12, -1.006};
  c.tilt = paper_tilt();
  c.orientation.kind = OrientationConfig::Kind::azimuth;
  c.orientation.azimuth_deg = 0;
  return c;
}

// What a fusion test configures: the science parts of the loader's Config (service/config.hpp).
struct ScienceConfig {
  InstrumentConfig instrument;
  SimulatorConfig simulator;
  ComparisonConfig comparison;
};

}  // namespace moura::test
