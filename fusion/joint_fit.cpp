#include "fusion/joint_fit.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <utility>

#include <fmt/format.h>

namespace moura {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDeg = 180.0 / std::numbers::pi;
constexpr double kMinute = 60.0;

// Parameter layout of one sensor.
constexpr int kB = 0, kO = 3, kG = 6, kC = 9, kM = 12, kClock = 21, kTau = 22, kK = 23;

double median_of(std::vector<double>& v) {
  if (v.empty()) return kNaN;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  double m = *mid;
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), mid));
  return m;
}

double mad_scale(std::vector<double> v) {
  const double m = median_of(v);
  for (double& x : v)
    x = std::abs(x - m);
  return 1.4826 * median_of(v);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const double pos = p * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

double seconds_between(TimeNs a, TimeNs b) {
  return static_cast<double>(b - a) * 1e-9;
}

// T_s from the TMP series x (times t): τ > 0 the sensor lags the TMP (first-order lag); τ < 0 the TMP lags
// the sensor: T_s = x + |τ|·dx/dt. A gap (> 600 s) restarts it. Between two minutes the input is the cubic
// Hermite through them with central-difference slopes (Catmull–Rom; the chord at a gap's edge, where it
// is the straight line), and the lag of a cubic is exact: y = x − τ·x′ + τ²·x″ − τ³·x‴ + C·e^(−t/τ).
// The straight line between minutes (exact for a piecewise-linear input) misses the curvature: its error
// is −h²/12·x″ on average, lagged into T_s, and a cloud's onset (x″ ≈ 2 °C/(600 s)²) made that
// ≈ 2·10⁻³ °C, ≈ 0.3 nT through the gain's ≈ 140 nT/°C, during the hours that tell ΔGAIN from ΔOFFSET.
void lag_series(const std::vector<double>& x, const std::vector<TimeNs>& t, double tau,
                const std::vector<double>& slope, std::vector<double>& out, bool cubic = true) {
  out.resize(x.size());
  if (tau <= 0) {
    for (std::size_t k = 0; k < x.size(); ++k)
      out[k] = x[k] - tau * slope[k];
    return;
  }
  const auto step = [&](std::size_t a, std::size_t b) {  // seconds from a to b, ∞ when not both finite
    return std::isfinite(x[a]) && std::isfinite(x[b]) ? seconds_between(t[a], t[b]) : kInf;
  };
  const double close = 1.5 * kMinute;
  for (std::size_t k = 0; k < x.size(); ++k) {
    if (!std::isfinite(x[k])) {
      out[k] = kNaN;
      continue;
    }
    const double h = k > 0 ? step(k - 1, k) : kInf;
    if (!(h <= 600) || !std::isfinite(out[k - 1])) {
      out[k] = x[k];
      continue;
    }
    const double x0 = x[k - 1], x1 = x[k], chord = (x1 - x0) / h;
    double m0 = chord, m1 = chord;
    if (cubic && h <= close && k >= 2 && step(k - 2, k - 1) <= close)
      m0 = (x1 - x[k - 2]) / seconds_between(t[k - 2], t[k]);
    if (cubic && h <= close && k + 1 < x.size() && step(k, k + 1) <= close)
      m1 = (x[k + 1] - x0) / seconds_between(t[k - 1], t[k + 1]);
    // x(s) = x0 + m0·s + c·s² + d·s³ on [0, h].
    const double c = (3 * chord - 2 * m0 - m1) / h, d = (m0 + m1 - 2 * chord) / (h * h);
    const double t2 = tau * tau, t3 = t2 * tau;
    const double yp0 = x0 - tau * m0 + t2 * 2 * c - t3 * 6 * d;
    const double yp1 = x1 - tau * (m0 + 2 * c * h + 3 * d * h * h) + t2 * (2 * c + 6 * d * h) - t3 * 6 * d;
    out[k] = yp1 + (out[k - 1] - yp0) * std::exp(-h / tau);
  }
}

Eigen::Matrix3d cross_matrix(const Eigen::Vector3d& a) {
  Eigen::Matrix3d m;
  m << 0, -a(2), a(1), a(2), 0, -a(0), -a(1), a(0), 0;
  return m;
}

// ω = −vee(skew G) as a 3 × 9 map of G's entries (row major).
Eigen::Matrix<double, 3, 9> omega_map() {
  Eigen::Matrix<double, 3, 9> l = Eigen::Matrix<double, 3, 9>::Zero();
  const auto at = [](int r, int c) { return 3 * r + c; };
  l(0, at(2, 1)) = -0.5, l(0, at(1, 2)) = 0.5;
  l(1, at(0, 2)) = -0.5, l(1, at(2, 0)) = 0.5;
  l(2, at(1, 0)) = -0.5, l(2, at(0, 1)) = 0.5;
  return l;
}

Uncertain make(double value, double var_stat, double var_sys) {
  Uncertain u;
  u.value = value;
  u.statistical = std::sqrt(std::max(var_stat, 0.0));
  u.systematic = std::sqrt(std::max(var_sys, 0.0));
  u.sigma = std::hypot(u.statistical, u.systematic);
  return u;
}

// Huber weight of a standardised residual.
double huber(double z, double k) {
  const double a = std::abs(z);
  return a <= k ? 1.0 : k / a;
}

std::string param_name(int k, int sensor) {
  static const char* comp = "XYZ";
  const std::string s = std::to_string(sensor + 1);
  if (k < kO) return fmt::format("bias {}{}", comp[k - kB], s);
  if (k < kG) return fmt::format("ΔOFFSET {}{}", comp[k - kO], s);
  if (k < kC) return fmt::format("ΔGAIN {}{}", comp[k - kG], s);
  if (k < kM) return fmt::format("coil slope {}{}", comp[k - kC], s);
  if (k < kClock) return fmt::format("G{}{} (sensor {})", "NED"[(k - kM) / 3], "NED"[(k - kM) % 3], s);
  if (k == kClock) return fmt::format("clock (sensor {})", s);
  return fmt::format("τ (sensor {})", s);
}

}  // namespace

double t_quantile_975(double dof) {
  static constexpr std::array<double, 30> table{12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306,
                                                2.262,  2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120,
                                                2.110,  2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
                                                2.060,  2.056, 2.052, 2.048, 2.045, 2.042};
  if (!(dof >= 1)) return table[0];
  if (dof <= 30) {
    const auto lo = static_cast<std::size_t>(std::floor(dof));
    const double f = dof - static_cast<double>(lo);
    const double a = table[lo - 1], b = lo < 30 ? table[lo] : 1.96 + 2.37 / 31;
    return a + f * (b - a);
  }
  return 1.96 + 2.37 / dof;  // Cornish–Fisher, first order
}

void polar_decomposition(const Eigen::Matrix3d& f, Eigen::Matrix3d& rotation, Eigen::Matrix3d& symmetric) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(f, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU();
  const Eigen::Matrix3d v = svd.matrixV();
  Eigen::Vector3d s = svd.singularValues();
  if ((u * v.transpose()).determinant() < 0) {  // a reflection: the smallest singular value turns sign
    u.col(2) = -u.col(2);
    s(2) = -s(2);
  }
  rotation = u * v.transpose();
  symmetric = v * s.asDiagonal() * v.transpose();
}

Eigen::Vector3d rotation_log(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.axis() * aa.angle();
}

Eigen::VectorXd huber_irls(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, double k, double& scale,
                           int& iterations, int max_iterations) {
  Eigen::VectorXd beta = x.colPivHouseholderQr().solve(y);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(y.size());
  scale = 0;
  for (iterations = 1; iterations <= max_iterations; ++iterations) {
    const Eigen::VectorXd e = y - x * beta;
    std::vector<double> ev(e.data(), e.data() + e.size());
    scale = mad_scale(ev);
    if (!(scale > 0)) break;
    for (Eigen::Index n = 0; n < e.size(); ++n)
      w(n) = huber(e(n) / scale, k);
    const Eigen::MatrixXd xw = x.transpose() * w.asDiagonal();
    const Eigen::VectorXd next = (xw * x).ldlt().solve(xw * y);
    const double change = (next - beta).norm();
    beta = next;
    if (change <= 1e-10 * (1 + beta.norm())) break;
  }
  return beta;
}

JointFit::JointFit(JointFitModel model, LabUncertainty lab, JointFitOptions options)
    : model_(std::move(model)), lab_(lab), o_(options) {}

void JointFit::push(const JointFitMinute& m) {
  if (!minutes_.empty() && m.time <= minutes_.back().time) return;
  minutes_.push_back(m);
  const auto window = static_cast<TimeNs>(o_.window_days * 86400.0 * 1e9);
  while (head_ < minutes_.size() && minutes_[head_].time <= m.time - window)
    ++head_;
  // The minutes that left the window are dropped once they are an eighth of it (at least a day's): the
  // vector holds at most 1.125 windows (and a day). Dropping them only once they were half of what is
  // stored let it grow to twice the window before the first drop (28 days of minutes for a 14-day window,
  // ≈ 10 MB at 256 bytes a minute, its capacity doubled to 16 MB at day 22.8): the soak's VmRSS growth over
  // days 14–28 (docs/benchmarks.md, "Soak"). Each drop moves the window down once (≈ 5 MB for 14 days).
  const auto drop_at = std::max<std::size_t>(1440, static_cast<std::size_t>(o_.window_days * 1440.0 / 8));
  if (head_ >= drop_at) {
    minutes_.erase(minutes_.begin(), minutes_.begin() + static_cast<std::ptrdiff_t>(head_));
    head_ = 0;
  }
}

namespace {

// Everything one sensor's fit needs, per stored minute.
struct Series {
  std::vector<TimeNs> t;
  std::vector<double> temp, slope;  // TMP (spikes replaced by the local median), dTMP/dt (°C/s)
  std::vector<bool> row;            // used by the fit
  std::size_t spikes = 0;
};

struct SensorFit {
  JointFitSensorResult out;
  // Per cluster (a day; an hour in a short campaign): the clock's component of the cluster's shift u_d
  // (leverage undone), whose kernel-weighted products, × cr, are the clock's statistical variance.
  std::vector<std::pair<std::int64_t, double>> clock_shift;
  std::int64_t bandwidth = 0;  // the kernel's reach in clusters (0: daily clusters, each on its own)
  double cr = 1;               // the clusters' small-sample factor (with the t factor)
};

// The median of a few values (a Hampel window), by insertion sort: the same value as median_of.
double small_median(std::vector<double>& v) {
  for (std::size_t i = 1; i < v.size(); ++i) {
    const double x = v[i];
    std::size_t j = i;
    for (; j > 0 && x < v[j - 1]; --j)
      v[j] = v[j - 1];
    v[j] = x;
  }
  const std::size_t mid = v.size() / 2;
  return v.size() % 2 == 0 ? 0.5 * (v[mid] + v[mid - 1]) : v[mid];
}

// Hampel screen of a series over ±half neighbours: true where a spike.
std::vector<bool> hampel(const std::vector<double>& x, std::size_t half, double threshold, double floor) {
  std::vector<bool> spike(x.size(), false);
  std::vector<double> w;
  for (std::size_t k = 0; k < x.size(); ++k) {
    if (!std::isfinite(x[k])) continue;
    w.clear();
    const std::size_t lo = k >= half ? k - half : 0, hi = std::min(x.size(), k + half + 1);
    for (std::size_t j = lo; j < hi; ++j)
      if (std::isfinite(x[j])) w.push_back(x[j]);
    if (w.size() < 5) continue;
    const double med = small_median(w);
    for (double& v : w)
      v = std::abs(v - med);
    const double mad = 1.4826 * small_median(w);
    if (std::abs(x[k] - med) > std::max(threshold * mad, floor)) spike[k] = true;
  }
  return spike;
}

// One minute of one sensor used by the fit.
struct Row {
  std::size_t k;
  std::int64_t day;
  Eigen::Matrix3d v;         // rows: v_c = M0·u_c (station frame)
  Eigen::Vector3d db, bdot;  // B_ref − B̄, Ḃ_ref
  Eigen::Vector3d bref;      // B_ref
  // p the projection the calibrator made (noisy); r = p − qc, qc = u_c·M0ᵀ·B_ref the configured projection;
  // q = qc + b_c + v_cᵀ·G·(B_ref − B̄), the axis's true projection at the current θ: the thermal regressors
  // that multiply the field use q, never p, whose noise would also be in r (errors in variables: a bias of
  // ΔGAIN of the order of +|T − T_G|·σ_p²/var(ΔT·δq), aliased ×20–30 into ΔOFFSET).
  std::array<double, 3> p, r, w, coil, qc, q;
  bool gravity;
};

// One axis's sums over a day, over its own parameters (at most kLocal: b, δO, δG, δC, G, clock, τ) in the
// order of idx (increasing): the upper triangle of Σ w·x·xᵀ, row major, and Σ w·x·e.
constexpr std::size_t kLocal = 17;
struct LocalSums {
  int n = 0;
  std::array<int, 16> idx{};
  std::array<double, kLocal * kLocal> h{};
  std::array<double, kLocal> g{};
};

// One axis's sums over a run of rows with the same axis direction v_c = M0·u_c (M0 constant), in the reduced
// regressors y = (its non-G parameters' regressors, B_ref − B̄): G's regressor is v_c(j)·δB(k), so over the
// run Σ w·(v⊗δB)(v⊗δB)ᵀ = v·vᵀ ⊗ Σ w·δB·δBᵀ and Σ w·x_a·(v⊗δB) = v ⊗ Σ w·x_a·δB: 45 products per row instead
// of the 136 of the full upper triangle. Expanded into LocalSums when v changes and at the day's end.
constexpr std::size_t kReduced = 9;  // ≤ 6 non-G parameters (b, δO, δG, δC, clock, τ) + 3
struct ReducedSums {
  bool have = false;
  int na = 0;                // non-G parameters
  std::array<int, 6> pos{};  // their positions in the axis's local list
  int g0 = 0;                // position of G's first entry in the local list
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  std::array<double, kReduced * kReduced> h{};  // upper triangle, row major
  std::array<double, kReduced> g{};
};

// One sensor's fit in progress: its inputs, and everything one step hands to the next.
struct SensorWork {
  SensorWork(int sensor, const JointFitMinute* minutes, std::size_t n, const JointFitModel& model,
             const LabUncertainty& lab_unc, const JointFitOptions& opt,
             const Eigen::Matrix<double, 3, 9>& omega, const std::vector<bool>& gate,
             const std::vector<bool>& gravity, const std::vector<Eigen::Vector3d>& rate, SensorFit& f)
      : s(sensor),
        mins(minutes),
        n_all(n),
        u(model.axes[static_cast<std::size_t>(sensor)]),
        ax(&model.axis[static_cast<std::size_t>(3 * sensor)]),
        lab(lab_unc),
        o(opt),
        lmap(omega),
        gated(gate),
        gravity_ok(gravity),
        bdot(rate),
        fit(f),
        out(f.out) {}

  // Inputs.
  int s;
  const JointFitMinute* mins;
  std::size_t n_all;
  const Eigen::Matrix3d& u;
  const JointFitAxisModel* ax;
  const LabUncertainty& lab;
  const JointFitOptions& o;
  const Eigen::Matrix<double, 3, 9>& lmap;
  const std::vector<bool>& gated;
  const std::vector<bool>& gravity_ok;
  const std::vector<Eigen::Vector3d>& bdot;
  SensorFit& fit;
  JointFitSensorResult& out;
  const std::function<void()>* progress = nullptr;  // called after each Gauss–Newton step (JointFit::result)

  // The temperature series and the rows.
  Series ser;
  std::vector<bool> tspike;
  std::vector<Row> rows;
  Eigen::Vector3d bsum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d msum = Eigen::Matrix3d::Zero();
  // Means for the centring.
  double tbar = 0;
  std::array<double, 3> qbar{}, coilbar{}, cnt{};
  std::array<bool, 3> coil_used{};
  std::array<double, 3> co{}, cg{}, cc{};
  // Active parameters and the priors.
  std::array<bool, kK> active{};
  Eigen::MatrixXd lambda;
  Eigen::MatrixXd agrav;
  Eigen::Vector3d ygrav = Eigen::Vector3d::Zero();
  double sigma_g = kInf;
  // Gauss–Newton IRLS.
  Eigen::VectorXd theta;
  std::vector<double> ts, tsp, tsm;
  std::array<std::vector<double>, 3> resid;
  std::array<double, 3> scale{1, 1, 1};
  // Damping of the steps within a pass (gauss_newton_step): the last full step in σ units, and the factor,
  // halved whenever a step turns back on the one before.
  Eigen::VectorXd last_step_sd;
  double damping = 1;
  // The long-run variance factor of each axis's residuals (1 + 2·Σ Bartlett-weighted autocorrelations):
  // minute residuals are correlated for hours, so the data carry fewer independent samples than rows,
  // and the priors must compete with that effective information, not with the row count.
  std::array<double, 3> inflation{1, 1, 1};
  Eigen::MatrixXd h;
  Eigen::VectorXd grad;
  std::vector<std::pair<std::int64_t, Eigen::VectorXd>> scores;
  std::vector<Eigen::MatrixXd> day_h;    // each day's share of H (upper triangle as accumulated)
  std::array<LocalSums, 3> local{};      // per axis, the current day's sums over its own parameters
  std::array<ReducedSums, 3> reduced{};  // per axis, the current run of one v_c (Kronecker form of G)
  double hstep = 30;                     // s, for dT_s/dτ
  Eigen::VectorXd cached_theta;          // the θ of the rows' q and of ts (evaluate); empty: none
  bool span_ok = true;
  // Covariance.
  Eigen::MatrixXd hfull;
  Eigen::MatrixXd lam;
  Eigen::MatrixXd hinv;
  Eigen::MatrixXd vstat, vsys, v;
  std::vector<Eigen::VectorXd> uds;  // the jackknife's per-day shifts u_d (empty for a short campaign)
  double t_clusters = 1.959964;      // the t quantile vstat carries (G − 1 degrees of freedom)
};

// The gate: the caller's flag, and hours in which a reference component moves fast; Ḃ_ref per minute.
void gate_minutes(const JointFitMinute* mins, std::size_t n_all, double rate_nt_per_min,
                  std::vector<bool>& gated, std::vector<Eigen::Vector3d>& bdot,
                  std::size_t& disturbed_minutes) {
  std::vector<std::int64_t> bad_hours;
  for (std::size_t k = 0; k < n_all; ++k) {
    gated[k] = mins[k].disturbed;
    if (k + 1 < n_all && seconds_between(mins[k].time, mins[k + 1].time) <= 1.5 * kMinute) {
      const Eigen::Vector3d d = mins[k + 1].reference - mins[k].reference;
      if (d.allFinite() && d.cwiseAbs().maxCoeff() > rate_nt_per_min)
        bad_hours.push_back(floor_div(mins[k].time, 3600 * kNsPerSecond));
    }
    // Ḃ_ref: the 4-point central difference where minutes k ± 1, k ± 2 are contiguous (response
    // sin(ωh)·(4 − cos ωh)/(3h): for a random walk through the INTERMAGNET filter it gives the clock 1.03×
    // its value, where the 2-point one, sin(ωh)/h, gives 1.17×: the clock regressor must not be attenuated
    // where the clock's information is, at periods of a few minutes); else 2-point, one-sided at a gap.
    const auto contiguous = [&](std::size_t a, std::size_t b) {
      return b < n_all && seconds_between(mins[a].time, mins[b].time) <= 1.5 * kMinute;
    };
    const bool prev = k > 0 && contiguous(k - 1, k);
    const bool next = contiguous(k, k + 1);
    if (prev && next && k > 1 && contiguous(k - 2, k - 1) && contiguous(k + 1, k + 2)) {
      const Eigen::Vector3d d1 = mins[k + 1].reference - mins[k - 1].reference;
      const Eigen::Vector3d d2 = mins[k + 2].reference - mins[k - 2].reference;
      const double h = seconds_between(mins[k - 2].time, mins[k + 2].time) / 4;
      if ((d1 + d2).allFinite()) {
        bdot[k] = (8 * d1 - d2) / (12 * h);
        continue;
      }
    }
    const TimeNs ta = prev ? mins[k - 1].time : mins[k].time, tb = next ? mins[k + 1].time : mins[k].time;
    const Eigen::Vector3d& a = prev ? mins[k - 1].reference : mins[k].reference;
    const Eigen::Vector3d& b = next ? mins[k + 1].reference : mins[k].reference;
    if (tb > ta && (b - a).allFinite()) bdot[k] = (b - a) / seconds_between(ta, tb);
  }
  std::size_t h = 0;
  for (std::size_t k = 0; k < n_all; ++k) {
    const std::int64_t hour = floor_div(mins[k].time, 3600 * kNsPerSecond);
    while (h < bad_hours.size() && bad_hours[h] < hour)
      ++h;
    if (h < bad_hours.size() && bad_hours[h] == hour) gated[k] = true;
    if (gated[k]) ++disturbed_minutes;
  }
}

// Gravity screening (shared by both sensors): gravity_ok where the down direction is finite and no spike.
void screen_gravity(const JointFitMinute* mins, std::size_t n_all, std::vector<bool>& gravity_ok,
                    std::size_t& gravity_spikes) {
  std::array<std::vector<double>, 3> g;
  for (auto& v : g)
    v.assign(n_all, kNaN);
  for (std::size_t k = 0; k < n_all; ++k) {
    const Eigen::Vector3d& d = mins[k].down_box;
    if (d.allFinite() && d.norm() > 0)
      for (int c = 0; c < 3; ++c)
        g[static_cast<std::size_t>(c)][k] = d(c) / d.norm();
  }
  std::array<std::vector<bool>, 3> sp;
  for (std::size_t c = 0; c < 3; ++c)
    sp[c] = hampel(g[c], 7, 6, 0.002);
  for (std::size_t k = 0; k < n_all; ++k) {
    const bool finite = std::isfinite(g[0][k]);
    const bool spike = sp[0][k] || sp[1][k] || sp[2][k];
    gravity_ok[k] = finite && !spike;
    if (finite && spike) ++gravity_spikes;
  }
}

// The sensor's temperature series, screened for spikes (replaced for the lag filter), and its dT/dt.
void temperature_series(SensorWork& w) {
  const std::size_t n_all = w.n_all;
  const JointFitMinute* mins = w.mins;
  Series& ser = w.ser;
  ser.t.resize(n_all);
  ser.temp.resize(n_all);
  for (std::size_t k = 0; k < n_all; ++k) {
    ser.t[k] = mins[k].time;
    ser.temp[k] = w.s == 0 ? mins[k].tmp1 : mins[k].tmp2;
  }
  w.tspike = hampel(ser.temp, 7, 6, 0.1);
  const std::vector<bool>& tspike = w.tspike;
  for (std::size_t k = 0; k < n_all; ++k)
    if (tspike[k]) {
      ++ser.spikes;
      // Replace by the mean of the nearest good neighbours, for the lag filter.
      double a = kNaN, b = kNaN;
      for (std::size_t j = k; j-- > 0;)
        if (!tspike[j] && std::isfinite(ser.temp[j])) {
          a = ser.temp[j];
          break;
        }
      for (std::size_t j = k + 1; j < n_all; ++j)
        if (!tspike[j] && std::isfinite(ser.temp[j])) {
          b = ser.temp[j];
          break;
        }
      ser.temp[k] = std::isfinite(a) && std::isfinite(b) ? 0.5 * (a + b) : (std::isfinite(a) ? a : b);
    }
  w.out.tmp_spikes = ser.spikes;
  ser.slope.assign(n_all, 0.0);
  for (std::size_t k = 0; k < n_all; ++k) {
    // dT/dt over ±2 minutes where contiguous.
    std::size_t lo = k, hi = k;
    for (int j = 0; j < 2 && lo > 0 && seconds_between(ser.t[lo - 1], ser.t[lo]) <= 1.5 * kMinute; ++j)
      --lo;
    for (int j = 0; j < 2 && hi + 1 < n_all && seconds_between(ser.t[hi], ser.t[hi + 1]) <= 1.5 * kMinute;
         ++j)
      ++hi;
    if (hi > lo && std::isfinite(ser.temp[hi]) && std::isfinite(ser.temp[lo]))
      ser.slope[k] = (ser.temp[hi] - ser.temp[lo]) / seconds_between(ser.t[lo], ser.t[hi]);
  }
}

// The rows: ungated minutes with a temperature, a reference and an M0; false (with the reason) if too few.
bool collect_rows(SensorWork& w) {
  JointFitSensorResult& out = w.out;
  const Series& ser = w.ser;
  const Eigen::Matrix3d& u = w.u;
  const JointFitAxisModel* ax = w.ax;
  std::vector<Row>& rows = w.rows;
  for (std::size_t k = 0; k < w.n_all; ++k) {
    const JointFitMinute& m = w.mins[k];
    if (w.gated[k]) {
      ++out.gated_minutes;
      continue;
    }
    if (w.tspike[k] || !std::isfinite(ser.temp[k]) || !m.reference.allFinite() ||
        !m.box_to_station.allFinite())
      continue;
    Row row;
    row.k = k;
    row.day = floor_div(m.time, kNsPerDay);
    bool any = false;
    const Eigen::Vector3d ref_box = m.box_to_station.transpose() * m.reference;
    for (int c = 0; c < 3; ++c) {
      const auto uc = static_cast<std::size_t>(c);
      const auto i = static_cast<std::size_t>(3 * w.s + c);
      row.v.row(c) = (m.box_to_station * u.row(c).transpose()).transpose();
      row.p[uc] = m.projection[i];
      row.qc[uc] = u.row(c).dot(ref_box);
      row.q[uc] = row.qc[uc];
      row.r[uc] = m.projection[i] - row.qc[uc];
      row.w[uc] = 1 - ax[c].gain_drift_per_c * (ser.temp[k] - ax[c].gain_reference_c);
      row.coil[uc] = std::isfinite(m.coil[i]) ? m.coil[i] : 0.0;
      any = any || std::isfinite(row.r[uc]);
    }
    if (!any) continue;
    row.db = m.reference;
    row.bref = m.reference;
    row.bdot = w.bdot[k];
    row.gravity = w.gravity_ok[k];
    w.bsum += m.reference;
    w.msum += m.box_to_station;
    rows.push_back(row);
  }
  out.n = rows.size();
  // A short campaign may have fewer (centre_rows decides, once the days are counted).
  const std::size_t least =
      w.o.short_min_days < w.o.min_days ? std::min(w.o.min_minutes, w.o.short_min_minutes) : w.o.min_minutes;
  if (rows.size() < least) {
    out.reason = fmt::format("{} usable minutes, {} needed", rows.size(), least);
    return false;
  }
  return true;
}

// Centres the field on B̄, sets the configured M0 (mean, as a rotation), counts the days; false if too few.
bool centre_rows(SensorWork& w) {
  JointFitSensorResult& out = w.out;
  std::vector<Row>& rows = w.rows;
  const Eigen::Vector3d bbar = w.bsum / static_cast<double>(rows.size());
  for (Row& row : rows)
    row.db -= bbar;
  {
    Eigen::Matrix3d rr, ss;
    polar_decomposition(w.msum / static_cast<double>(rows.size()), rr, ss);
    out.configured = rr;
  }
  std::vector<std::int64_t> days;
  for (const Row& row : rows)
    if (days.empty() || days.back() != row.day) days.push_back(row.day);
  out.days = days.size();
  if (days.size() >= w.o.min_days) {
    if (rows.size() < w.o.min_minutes) {
      out.reason = fmt::format("{} usable minutes, {} needed", rows.size(), w.o.min_minutes);
      return false;
    }
    return true;
  }
  if (w.o.short_min_days < w.o.min_days && days.size() >= w.o.short_min_days &&
      rows.size() >= w.o.short_min_minutes) {
    // Too few days for daily clusters: hourly blocks, whose correlation the HAC kernel counts.
    out.short_campaign = true;
    for (Row& row : rows)
      row.day = floor_div(w.mins[row.k].time, 3600 * kNsPerSecond);
    return true;
  }
  out.reason = fmt::format("{} days of minutes, {} needed for daily clusters", days.size(), w.o.min_days);
  return false;
}

// Uncentred thermal regressors of axis c at T_s = ts.
void regressors(const JointFitAxisModel* ax, const Row& row, int c, double ts, double& xo, double& xg,
                double& xc) {
  const JointFitAxisModel& a = ax[c];
  const auto uc = static_cast<std::size_t>(c);
  xo = a.offset_nt * (ts - a.offset_reference_c) / (a.gain * row.w[uc]);
  xg = -(ts - a.gain_reference_c) * row.q[uc] / row.w[uc];
  xc = row.coil[uc] * (ts - a.coil_reference_c) / (a.gain * row.w[uc]);
}

// Means for the centring: T̄, the mean projections and coil fields, the regressors' means at τ = 0.
void centring_means(SensorWork& w) {
  const std::vector<Row>& rows = w.rows;
  const Series& ser = w.ser;
  double& tbar = w.tbar;
  auto &qbar = w.qbar, &coilbar = w.coilbar, &cnt = w.cnt;
  auto &co = w.co, &cg = w.cg, &cc = w.cc;
  for (const Row& row : rows)
    tbar += ser.temp[row.k];
  tbar /= static_cast<double>(rows.size());
  w.out.temperature_mean_c = tbar;
  for (const Row& row : rows)
    for (std::size_t c = 0; c < 3; ++c)
      if (std::isfinite(row.r[c])) qbar[c] += row.p[c], coilbar[c] += row.coil[c], cnt[c] += 1;
  for (std::size_t c = 0; c < 3; ++c) {
    qbar[c] /= std::max(cnt[c], 1.0);
    coilbar[c] /= std::max(cnt[c], 1.0);
    for (const Row& row : rows)
      w.coil_used[c] = w.coil_used[c] || row.coil[c] != 0;
  }
  // Uncentred thermal regressors at T_s; their means (at τ = 0) centre them.
  for (const Row& row : rows)
    for (int c = 0; c < 3; ++c) {
      const auto uc = static_cast<std::size_t>(c);
      if (!std::isfinite(row.r[uc])) continue;
      double xo, xg, xc;
      regressors(w.ax, row, c, ser.temp[row.k], xo, xg, xc);
      co[uc] += xo, cg[uc] += xg, cc[uc] += xc;
    }
  for (std::size_t c = 0; c < 3; ++c)
    co[c] /= std::max(cnt[c], 1.0), cg[c] /= std::max(cnt[c], 1.0), cc[c] /= std::max(cnt[c], 1.0);
}

// Active parameters, and the priors Λ (systematic): ΔGAIN, coil slope, τ, clock, the symmetric part of G.
void active_and_priors(SensorWork& w) {
  std::array<bool, kK>& active = w.active;
  active.fill(true);
  for (int c = 0; c < 3; ++c) {
    const auto uc = static_cast<std::size_t>(c);
    if (w.cnt[uc] == 0) active[kB + c] = active[kO + c] = active[kG + c] = false;
    if (!w.coil_used[uc]) active[kC + c] = false;
  }
  w.lambda = Eigen::MatrixXd::Zero(kK, kK);
  Eigen::MatrixXd& lambda = w.lambda;
  for (int c = 0; c < 3; ++c) {
    const auto i = static_cast<std::size_t>(3 * w.s + c);
    lambda(kG + c, kG + c) = 1 / std::pow(w.lab.gain_drift_per_c[i], 2);
    lambda(kC + c, kC + c) = 1 / std::pow(w.lab.coil_constant_per_c[i], 2);
  }
  lambda(kTau, kTau) = 1 / std::pow(w.o.tau_prior_s, 2);
  lambda(kClock, kClock) = 1 / std::pow(w.o.clock_prior_s, 2);
  for (int j = 0; j < 3; ++j)
    for (int k = j; k < 3; ++k) {
      Eigen::VectorXd a = Eigen::VectorXd::Zero(kK);
      if (j == k) {
        a(kM + 3 * j + k) = 1;
      } else {
        a(kM + 3 * j + k) = 0.5;
        a(kM + 3 * k + j) = 0.5;
      }
      lambda += a * a.transpose() / std::pow(w.o.scale_skew_prior, 2);
    }
}

// Gravity: mean down in the station frame by M0, its σ, and its pseudo-observations added to Λ.
void gravity_constraint(SensorWork& w) {
  const LabUncertainty& lab_ = w.lab;
  Eigen::Vector3d d0 = Eigen::Vector3d::Zero();
  double tacc = 0, ng = 0;
  std::vector<std::pair<std::int64_t, Eigen::Vector3d>> gdays;
  for (const Row& row : w.rows) {
    if (!row.gravity) continue;
    const JointFitMinute& m = w.mins[row.k];
    const Eigen::Vector3d d = m.box_to_station * m.down_box.normalized();
    d0 += d;
    tacc += m.tmp1;
    ng += 1;
    if (gdays.empty() || gdays.back().first != row.day) gdays.emplace_back(row.day, Eigen::Vector3d::Zero());
    gdays.back().second += d;
  }
  w.agrav = Eigen::MatrixXd::Zero(3, kK);
  double& sigma_g = w.sigma_g;
  if (ng > 0) {
    d0.normalize();
    tacc /= ng;
    const double align = lab_.gravity_alignment_deg / kDeg;
    const double drift =
        lab_.accelerometer_zero_drift_g_per_c * std::abs(tacc - lab_.accelerometer_reference_c);
    double scatter = 0;
    if (gdays.size() > 1) {
      for (const auto& [day, v] : gdays)
        scatter += (v.normalized() - d0).squaredNorm();
      scatter /= static_cast<double>(gdays.size() * (gdays.size() - 1));
    }
    sigma_g = std::sqrt(align * align + drift * drift + scatter);
    const Eigen::Matrix<double, 3, 9> a = -cross_matrix(d0) * w.lmap;
    w.agrav.block(0, kM, 3, 9) = a;
    w.ygrav = (Eigen::Matrix3d::Identity() - d0 * d0.transpose()) * (Eigen::Vector3d::UnitZ() - d0);
    w.lambda += w.agrav.transpose() * w.agrav / (sigma_g * sigma_g);
    w.out.used_gravity = true;
  }
  w.out.gravity_sigma_deg = sigma_g * kDeg;
}

// A run's reduced sums into the axis's local sums (upper triangle over the local positions), zeroed.
void expand_reduced(ReducedSums& rs, LocalSums& l) {
  if (!rs.have) return;
  const int na = rs.na;
  const auto at = [&](int p, int q) -> double& {  // the local upper-triangle entry of positions p, q
    if (p > q) std::swap(p, q);
    return l.h[static_cast<std::size_t>(p) * kLocal + static_cast<std::size_t>(q)];
  };
  const auto red = [&](int p, int q) {  // the reduced sum of entries p, q
    if (p > q) std::swap(p, q);
    return rs.h[static_cast<std::size_t>(p) * kReduced + static_cast<std::size_t>(q)];
  };
  const Eigen::Vector3d& v = rs.v;
  for (int a = 0; a < na; ++a) {
    const int pa = rs.pos[static_cast<std::size_t>(a)];
    l.g[static_cast<std::size_t>(pa)] += rs.g[static_cast<std::size_t>(a)];
    for (int b = a; b < na; ++b)
      at(pa, rs.pos[static_cast<std::size_t>(b)]) += red(a, b);
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k)
        at(pa, rs.g0 + 3 * j + k) += v(j) * red(a, na + k);
  }
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) {
      const int pg = rs.g0 + 3 * j + k;
      l.g[static_cast<std::size_t>(pg)] += v(j) * rs.g[static_cast<std::size_t>(na + k)];
      for (int jj = j; jj < 3; ++jj)
        for (int kk = jj == j ? k : 0; kk < 3; ++kk)
          at(pg, rs.g0 + 3 * jj + kk) += v(j) * v(jj) * red(na + k, na + kk);
    }
  rs.h.fill(0);
  rs.g.fill(0);
  rs.have = false;
}

// One axis of one row at θ: its residual (into resid), and with weights its share of H, gradient, day score.
void evaluate_axis(SensorWork& w, const Row& row, int c, double tk, double temp, bool accumulate) {
  const Eigen::VectorXd& theta = w.theta;
  const std::array<bool, kK>& active = w.active;
  const auto uc = static_cast<std::size_t>(c);
  if (!std::isfinite(row.r[uc])) return;
  std::array<int, 16> idx{};
  std::array<double, 16> x{};
  const JointFitAxisModel& a = w.ax[c];
  double xo, xg, xc;
  regressors(w.ax, row, c, tk, xo, xg, xc);
  xo -= w.co[uc], xg -= w.cg[uc], xc -= w.cc[uc];
  const double gw = a.gain * row.w[uc];
  const double lab_sens = (a.offset_nt * a.offset_drift_per_c - a.gain * a.gain_drift_per_c * row.q[uc] +
                           a.coil_constant_per_c * row.coil[uc]) /
                          gw;
  const Eigen::Vector3d vc = row.v.row(c).transpose();
  // The station sees (I + G)·B_ref(t − Δt): about B̄, to first order, vᵀ·G·(δB − Δt·Ḃ) − Δt·vᵀ·Ḃ, so the
  // clock's regressor is −vᵀ·(I + G)·Ḃ (with −vᵀ·Ḃ alone a site factor s gave the clock × s) and G's
  // is v ⊗ (δB − Δt·Ḃ).
  const Eigen::Vector3d dbe = row.db - theta(kClock) * row.bdot;
  Eigen::Vector3d gbdot = row.bdot;
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k)
      gbdot(j) += theta(kM + 3 * j + k) * row.bdot(k);
  double f = theta(kB + c) + theta(kO + c) * xo + theta(kG + c) * xg + theta(kC + c) * xc +
             lab_sens * (tk - temp) - theta(kClock) * vc.dot(row.bdot);
  int n = 0;
  idx[static_cast<std::size_t>(n)] = kB + c, x[static_cast<std::size_t>(n++)] = 1;
  if (active[kO + c]) idx[static_cast<std::size_t>(n)] = kO + c, x[static_cast<std::size_t>(n++)] = xo;
  idx[static_cast<std::size_t>(n)] = kG + c, x[static_cast<std::size_t>(n++)] = xg;
  if (active[kC + c]) idx[static_cast<std::size_t>(n)] = kC + c, x[static_cast<std::size_t>(n++)] = xc;
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) {
      const double xv = vc(j) * dbe(k);
      f += theta(kM + 3 * j + k) * xv;
      idx[static_cast<std::size_t>(n)] = kM + 3 * j + k, x[static_cast<std::size_t>(n++)] = xv;
    }
  idx[static_cast<std::size_t>(n)] = kClock, x[static_cast<std::size_t>(n++)] = -vc.dot(gbdot);
  const double e = row.r[uc] - f;
  w.resid[uc].push_back(e);
  if (!accumulate) return;
  const double dts = (w.tsp[row.k] - w.tsm[row.k]) / (2 * w.hstep);
  const double sens = theta(kO + c) * a.offset_nt / gw - theta(kG + c) * row.q[uc] / row.w[uc] +
                      theta(kC + c) * row.coil[uc] / gw + lab_sens;
  idx[static_cast<std::size_t>(n)] = kTau, x[static_cast<std::size_t>(n++)] = dts * sens;
  const double sc = w.scale[uc];
  const double wt = huber(e / sc, w.o.huber_k) / (sc * sc * w.inflation[uc]);
  // Into the axis's packed sums of the day (the index list is the same for every row of the axis:
  // contiguous, and flushed into the day's share once a day, which is most of the fit's time saved), through
  // the run's reduced sums (G in Kronecker form while v_c stays the same).
  LocalSums& l = w.local[uc];
  l.n = n;
  l.idx = idx;
  ReducedSums& rs = w.reduced[uc];
  if (rs.have && rs.v != vc) expand_reduced(rs, l);
  if (!rs.have) {
    rs.have = true;
    rs.v = vc;
    rs.na = 0;
    for (int p = 0; p < n; ++p) {
      const int k = idx[static_cast<std::size_t>(p)];
      if (k >= kM && k < kClock) {
        if (k == kM) rs.g0 = p;
      } else {
        rs.pos[static_cast<std::size_t>(rs.na++)] = p;
      }
    }
  }
  std::array<double, kReduced> y{};
  const int na = rs.na, ny = na + 3;
  for (int a = 0; a < na; ++a)
    y[static_cast<std::size_t>(a)] = x[static_cast<std::size_t>(rs.pos[static_cast<std::size_t>(a)])];
  for (int k = 0; k < 3; ++k)
    y[static_cast<std::size_t>(na + k)] = dbe(k);
  for (int p = 0; p < ny; ++p) {
    const auto up = static_cast<std::size_t>(p);
    const double wy = wt * y[up];
    rs.g[up] += wy * e;
    double* hp = &rs.h[up * kReduced];
    for (int q = p; q < ny; ++q)
      hp[q] += wy * y[static_cast<std::size_t>(q)];
  }
}

// The axes' packed sums into the current day's share of H, the gradient and the day's score; zeroed.
void flush_local(SensorWork& w) {
  if (w.day_h.empty()) return;
  Eigen::VectorXd& g = w.scores.back().second;
  Eigen::MatrixXd& hd = w.day_h.back();
  for (std::size_t c = 0; c < 3; ++c)
    expand_reduced(w.reduced[c], w.local[c]);
  for (LocalSums& l : w.local) {
    for (int p = 0; p < l.n; ++p) {
      const auto up = static_cast<std::size_t>(p);
      const int ip = l.idx[up];
      w.grad(ip) += l.g[up];
      g(ip) += l.g[up];
      for (int q = p; q < l.n; ++q)
        hd(ip, l.idx[static_cast<std::size_t>(q)]) += l.h[up * kLocal + static_cast<std::size_t>(q)];
    }
    l.h.fill(0);
    l.g.fill(0);
    l.n = 0;
  }
}

// The rows' true projections at the current θ: q = qc + b_c + v_cᵀ·G·(B_ref − B̄). The bias carries the
// constant part (the rotation error's ≈ 1° × 45 000 nT, the site difference), G the variation's (a site
// factor is affine: G·B_ref would scale the main field by it). Its dependence on θ is neglected in the
// Jacobian: ∂q/∂θ times ΔGAIN·ΔT is 10⁻⁴ of the direct terms.
void refresh_projections(SensorWork& w) {
  Eigen::Matrix3d gm;
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k)
      gm(j, k) = w.theta(kM + 3 * j + k);
  // The bias without the constant the centred thermal regressors leave in it (δO·co + δG·cg + δC·cc: up
  // to hundreds of nT on Z2, which would be 0.6 % of q in the lag term).
  std::array<double, 3> b{};
  for (int c = 0; c < 3; ++c) {
    const auto uc = static_cast<std::size_t>(c);
    b[uc] = w.theta(kB + c) - w.theta(kO + c) * w.co[uc] - w.theta(kG + c) * w.cg[uc] -
            w.theta(kC + c) * w.cc[uc];
  }
  for (Row& row : w.rows) {
    const Eigen::Vector3d gb = gm * row.db;
    for (int c = 0; c < 3; ++c)
      row.q[static_cast<std::size_t>(c)] =
          row.qc[static_cast<std::size_t>(c)] + b[static_cast<std::size_t>(c)] + row.v.row(c).dot(gb);
  }
}

// One pass at θ: residuals (into resid), and with weights (scale known) H, gradient, day scores.
void evaluate(SensorWork& w, bool accumulate) {
  const Series& ser = w.ser;
  // The projections and T_s depend on θ only: the pass that follows a step's residual pass at the same θ
  // (the next step's weighted one) reuses them.
  if (!(w.cached_theta.size() == w.theta.size() && w.cached_theta == w.theta)) {
    refresh_projections(w);
    lag_series(ser.temp, ser.t, w.theta(kTau), ser.slope, w.ts);
    w.cached_theta = w.theta;
  }
  if (accumulate) {
    lag_series(ser.temp, ser.t, w.theta(kTau) + w.hstep, ser.slope, w.tsp);
    lag_series(ser.temp, ser.t, w.theta(kTau) - w.hstep, ser.slope, w.tsm);
    w.h.setZero();
    w.grad.setZero();
    w.scores.clear();
    w.day_h.clear();
  }
  for (auto& v : w.resid)
    v.clear();
  for (const Row& row : w.rows) {
    if (accumulate && (w.scores.empty() || w.scores.back().first != row.day)) {
      flush_local(w);
      w.scores.emplace_back(row.day, Eigen::VectorXd::Zero(kK));
      w.day_h.push_back(Eigen::MatrixXd::Zero(kK, kK));
    }
    const double tk = w.ts[row.k], temp = ser.temp[row.k];
    for (int c = 0; c < 3; ++c)
      evaluate_axis(w, row, c, tk, temp, accumulate);
  }
  if (accumulate) {
    flush_local(w);
    // Symmetric (the accumulation fills, for each pair, the entry in the order of the row's list).
    for (Eigen::MatrixXd& hd : w.day_h) {
      for (int p = 0; p < kK; ++p)
        for (int q = p + 1; q < kK; ++q) {
          const double v = hd(p, q) + hd(q, p);
          hd(p, q) = hd(q, p) = v;
        }
      w.h += hd;
    }
  }
}

// Robust span at τ = 0: below min_span_c, ΔOFFSET and τ are left at the lab's (redone at the end).
void initial_span(SensorWork& w) {
  lag_series(w.ser.temp, w.ser.t, 0, w.ser.slope, w.ts);
  w.cached_theta.resize(0);  // ts is no longer evaluate's
  std::vector<double> tv;
  for (const Row& row : w.rows)
    tv.push_back(w.ts[row.k]);
  const double span = percentile(tv, 0.98) - percentile(tv, 0.02);
  if (span < w.o.min_span_c) {
    w.span_ok = false;
    for (int c = 0; c < 3; ++c)
      w.active[kO + c] = false;
    w.active[kTau] = false;
  }
}

// Pins the inactive parameters: zero rows and columns of hfull (diagonal 1), and of rhs and lam when given.
void pin_inactive(SensorWork& w, Eigen::VectorXd* rhs, Eigen::MatrixXd* lam) {
  for (int k = 0; k < kK; ++k)
    if (!w.active[static_cast<std::size_t>(k)]) {
      w.hfull.row(k).setZero();
      w.hfull.col(k).setZero();
      w.hfull(k, k) = 1;
      if (rhs) (*rhs)(k) = 0;
      if (lam) {
        lam->row(k).setZero();
        lam->col(k).setZero();
      }
    }
}

// Convergence of a pass: every parameter's step under this fraction of its σ, and no axis's scale changing
// by a larger fraction. The first pass only gives the residuals of the long-run inflation and the second
// pass's start: to a twentieth of a σ it is done. On long windows it converges slowly (a rate of 0.9 and
// more per step on the nuisance biases, where the data alone weigh against the priors; the second pass,
// with the inflation, converges at about half that rate), and to 10⁻³ σ it used up max_iterations.
// Nor does it need more than kFirstPassIterations steps: after them the biases are within a fraction of
// their σ, whose effect on the residuals' autocorrelation is far below its own sampling error.
constexpr double kTolerance = 1e-3, kFirstPassTolerance = 0.05;
constexpr int kFirstPassIterations = 20;

// One Gauss–Newton step with new scales; true when converged (it ≥ 3, step and scale change under
// `tolerance`).
//
// The IRLS map (Huber weights and MAD scales from the residuals, the lag's series at the new τ) is not
// smooth: a row crossing the Huber corner or the median moving to its neighbour makes it jump, and on a
// long window it can settle into a cycle of two points a few 10⁻³ σ apart, each step undoing the last,
// that never meets the 10⁻³ σ test (seen in the month's soak, docs/joint_fit.md). So a step that turns back
// on the one before (negative inner product of the two in σ units) halves the damping of this and every later
// step of the pass: a cycle's steps then shrink geometrically, and a plain contraction (steps of one sign) is
// never damped. Convergence is judged on the step taken.
bool gauss_newton_step(SensorWork& w, int it, double tolerance) {
  Eigen::VectorXd& theta = w.theta;
  const Eigen::MatrixXd& agrav = w.agrav;
  const double sigma_g = w.sigma_g;
  std::array<double, 3>& scale = w.scale;
  evaluate(w, true);
  w.hfull = w.h + w.lambda;
  Eigen::VectorXd rhs = w.grad - w.lambda * theta;
  if (w.out.used_gravity)
    rhs += agrav.transpose() * (w.ygrav - agrav * theta) / (sigma_g * sigma_g) +
           agrav.transpose() * agrav * theta / (sigma_g * sigma_g);
  pin_inactive(w, &rhs, nullptr);
  // Jacobi-scaled solve.
  const Eigen::MatrixXd& hfull = w.hfull;
  const Eigen::VectorXd d = hfull.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd hs = d.asDiagonal() * hfull * d.asDiagonal();
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(hs);
  Eigen::VectorXd step = d.asDiagonal() * ldlt.solve(d.asDiagonal() * rhs);
  step(kTau) = std::clamp(step(kTau), -1800.0, 1800.0);
  const Eigen::VectorXd sd = (d.asDiagonal() * ldlt.solve(Eigen::MatrixXd::Identity(kK, kK)) * d.asDiagonal())
                                 .diagonal()
                                 .cwiseMax(0)
                                 .cwiseSqrt();
  Eigen::VectorXd step_sd = Eigen::VectorXd::Zero(kK);
  for (int k = 0; k < kK; ++k)
    if (w.active[static_cast<std::size_t>(k)] && sd(k) > 0) step_sd(k) = step(k) / sd(k);
  if (it >= 3 && w.last_step_sd.size() == kK && step_sd.dot(w.last_step_sd) < 0) w.damping *= 0.5;
  w.last_step_sd = step_sd;
  theta += w.damping * step;
  // New scales from the new residuals.
  evaluate(w, false);
  double scale_change = 0;
  for (std::size_t c = 0; c < 3; ++c) {
    if (w.resid[c].empty()) continue;
    const double ns = std::max(mad_scale(w.resid[c]), 1e-6);
    scale_change = std::max(scale_change, std::abs(ns / scale[c] - 1));
    scale[c] = ns;
  }
  const double rel = w.damping * step_sd.cwiseAbs().maxCoeff();
  return it >= 3 && rel < tolerance && scale_change < tolerance;
}

// Long-run variance of the standardised, Huber-limited residuals of each axis (Bartlett, 6 h) into inflation.
void long_run_inflation(SensorWork& w) {
  for (std::size_t c = 0; c < 3; ++c) {
    const std::vector<double>& e = w.resid[c];
    if (e.size() < 10) continue;
    std::vector<double> z(e.size());
    for (std::size_t j = 0; j < e.size(); ++j)
      z[j] = std::clamp(e[j] / w.scale[c], -w.o.huber_k, w.o.huber_k);
    double mz = 0;
    for (double v : z)
      mz += v;
    mz /= static_cast<double>(z.size());
    for (double& v : z)
      v -= mz;
    double c0 = 0;
    for (double v : z)
      c0 += v * v;
    const std::size_t lags = std::min<std::size_t>(w.o.long_run_lags, z.size() / 4);
    double sum = 0;
    for (std::size_t l = 1; l <= lags; ++l) {
      double cl = 0;
      for (std::size_t j = l; j < z.size(); ++j)
        cl += z[j] * z[j - l];
      sum += (1 - static_cast<double>(l) / static_cast<double>(lags + 1)) * cl / c0;
    }
    w.inflation[c] = std::max(1.0, 1 + 2 * sum);
  }
}

// Gauss–Newton IRLS: initial scales, a first pass (to kFirstPassTolerance), the long-run inflation, the
// second pass to kTolerance; `converged` is the second pass's.
void gauss_newton(SensorWork& w) {
  w.theta = Eigen::VectorXd::Zero(kK);
  w.h.resize(kK, kK);
  w.grad.resize(kK);
  initial_span(w);
  // Diagonal of h in the accumulation (evaluate) counts each entry once; off-diagonals are symmetrised.
  int it = 0;
  bool converged = false;
  evaluate(w, false);
  for (std::size_t c = 0; c < 3; ++c) {
    w.scale[c] = w.resid[c].empty() ? 1 : std::max(mad_scale(w.resid[c]), 1e-6);
  }
  w.hfull.resize(kK, kK);
  int total_it = 0;
  for (int pass = 0; pass < 2; ++pass) {
    converged = false;
    w.damping = 1;
    w.last_step_sd.resize(0);
    const int cap = pass == 0 ? std::min(w.o.max_iterations, kFirstPassIterations) : w.o.max_iterations;
    for (it = 1; it <= cap; ++it) {
      ++total_it;
      const bool done = gauss_newton_step(w, it, pass == 0 ? kFirstPassTolerance : kTolerance);
      if (w.progress && *w.progress) (*w.progress)();
      if (done) {
        converged = true;
        break;
      }
    }
    if (pass == 1) break;
    long_run_inflation(w);
  }
  it = total_it;
  w.out.iterations = it;
  w.out.converged = converged;
}

// The statistical meat: the delete-one-day jackknife in its one-step form (CR3), such that H⁻¹·meat·H⁻¹ = Σ
// u_d u_dᵀ.
Eigen::MatrixXd jackknife_meat(const SensorWork& w, std::vector<Eigen::VectorXd>& uds) {
  const std::array<bool, kK>& active = w.active;
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(kK, kK);
  for (std::size_t d = 0; d < w.scores.size(); ++d) {
    Eigen::MatrixXd hd = w.hfull - w.day_h[d];
    for (int k = 0; k < kK; ++k)
      if (!active[static_cast<std::size_t>(k)]) {
        hd.row(k).setZero();
        hd.col(k).setZero();
        hd(k, k) = 1;
      }
    Eigen::VectorXd g = w.scores[d].second;
    for (int k = 0; k < kK; ++k)
      if (!active[static_cast<std::size_t>(k)]) g(k) = 0;
    const Eigen::VectorXd dh = hd.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
    const Eigen::VectorXd ud =
        dh.asDiagonal() * (dh.asDiagonal() * hd * dh.asDiagonal()).ldlt().solve(dh.asDiagonal() * g);
    const Eigen::VectorXd hg = w.hfull * ud;  // meat such that H⁻¹·meat·H⁻¹ = Σ u_d u_dᵀ
    meat += hg * hg.transpose();
    uds.push_back(ud);
  }
  return meat;
}

// The statistical meat of a short campaign: the hourly blocks' scores g_h, Σ_h Σ_l k(l)·g_h·g_{h+l}ᵀ with the
// Bartlett kernel k(l) = 1 − |l|/(L + 1) over the hours' distance l (gaps count), L = short_bandwidth_h.
Eigen::MatrixXd hac_meat(const SensorWork& w, std::vector<std::pair<std::int64_t, double>>& clock_shift) {
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(kK, kK);
  const auto bw = static_cast<std::int64_t>(w.o.short_bandwidth_h);
  // Each block's score with its leverage undone as in the jackknife (u_h = (H − H_h)⁻¹·g_h, carried back by
  // H): with 23 parameters and 24–48 blocks, the plain scores sum to zero in every fitted direction and
  // their spread is far too small.
  std::vector<Eigen::VectorXd> g(w.scores.size());
  for (std::size_t d = 0; d < w.scores.size(); ++d) {
    Eigen::MatrixXd hd = w.hfull - w.day_h[d];
    Eigen::VectorXd gd = w.scores[d].second;
    for (int k = 0; k < kK; ++k)
      if (!w.active[static_cast<std::size_t>(k)]) {
        hd.row(k).setZero();
        hd.col(k).setZero();
        hd(k, k) = 1;
        gd(k) = 0;
      }
    const Eigen::VectorXd dh = hd.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
    const Eigen::VectorXd ud =
        dh.asDiagonal() * (dh.asDiagonal() * hd * dh.asDiagonal()).ldlt().solve(dh.asDiagonal() * gd);
    g[d] = w.hfull * ud;
    clock_shift.emplace_back(w.scores[d].first, ud(kClock));
  }
  for (std::size_t a = 0; a < g.size(); ++a) {
    meat += g[a] * g[a].transpose();
    for (std::size_t b = a + 1; b < g.size(); ++b) {
      const std::int64_t lag = w.scores[b].first - w.scores[a].first;
      if (lag > bw) break;
      const double k = 1 - static_cast<double>(lag) / static_cast<double>(bw + 1);
      const Eigen::MatrixXd c = k * g[a] * g[b].transpose();
      meat += c + c.transpose();
    }
  }
  return meat;
}

// The final pass at θ̂ for H and the day scores; H⁻¹ and the statistical, systematic and total covariances.
void covariance(SensorWork& w) {
  evaluate(w, true);
  w.hfull = w.h + w.lambda;
  w.lam = w.lambda;
  pin_inactive(w, nullptr, &w.lam);
  const Eigen::MatrixXd& hfull = w.hfull;
  const Eigen::VectorXd dsc = hfull.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  Eigen::MatrixXd hinv =
      dsc.asDiagonal() *
      (dsc.asDiagonal() * hfull * dsc.asDiagonal()).ldlt().solve(Eigen::MatrixXd::Identity(kK, kK)) *
      dsc.asDiagonal();
  for (int k = 0; k < kK; ++k)
    if (!w.active[static_cast<std::size_t>(k)]) {
      hinv.row(k).setZero();
      hinv.col(k).setZero();
    }
  // Statistical covariance: the delete-one-day jackknife in its one-step form (CR3), u_d = (H − H_d)⁻¹·g_d,
  // V = (G−1)/G·Σ u_d·u_dᵀ: with a handful of days the plain sandwich (CR1) is biased low.
  Eigen::MatrixXd meat;
  double cr = 1;
  w.fit.clock_shift.clear();
  w.fit.bandwidth = 0;
  if (w.out.short_campaign) {
    // A short campaign: the hourly blocks' scores with a Bartlett kernel over bandwidth hours (HAC), the
    // t factor with hours/bandwidth degrees of freedom (the count of independent stretches).
    meat = hac_meat(w, w.fit.clock_shift);
    w.fit.bandwidth = static_cast<std::int64_t>(w.o.short_bandwidth_h);
    const double hours = static_cast<double>(w.scores.size());
    const double bw = static_cast<double>(std::max<std::size_t>(w.o.short_bandwidth_h, 1));
    if (w.o.t_quantile) cr = std::pow(t_quantile_975(std::max(1.0, hours / bw)) / 1.959964, 2);
  } else {
    w.uds.clear();
    meat = jackknife_meat(w, w.uds);
    for (std::size_t d = 0; d < w.uds.size(); ++d)
      w.fit.clock_shift.emplace_back(w.scores[d].first, w.uds[d](kClock));
    const double ncl = static_cast<double>(w.scores.size());
    cr = (ncl - 1) / ncl;
    if (w.o.t_quantile) {
      w.t_clusters = t_quantile_975(ncl - 1);
      cr *= std::pow(w.t_clusters / 1.959964, 2);
    }
  }
  const Eigen::MatrixXd vstat = cr * hinv * meat * hinv;
  Eigen::MatrixXd vsys = hinv * w.lam * hinv;
  vsys(kClock, kClock) += w.o.clock_quantum_s * w.o.clock_quantum_s / 12;
  const Eigen::MatrixXd v = vstat + vsys;
  w.out.covariance = v;
  w.out.covariance_statistical = vstat;
  w.out.covariance_systematic = vsys;
  w.fit.cr = cr;
  w.hinv = hinv;
  w.vstat = vstat;
  w.vsys = vsys;
  w.v = v;
}

// With a thermal lag fitted (|τ̂| > 3σ and > lag_gain_min_s) and JointFitOptions::lag_keeps_lab_gain,
// ΔGAIN stays the lab's with the lab's σ, and ΔOFFSET is read from the axis's total thermal coefficient
// κ = OFFSET·δO/GAIN − δG·q̄ alone: θ moves along a = e_δG + (q̄·GAIN/OFFSET)·e_δO (κ fixed) to δG = 0,
// θ' = θ − θ_δG·a, so V' = P·V·Pᵀ with P = I − a·e_δGᵀ, and the lab's ΔGAIN variance along a goes into the
// systematic part. What tells ΔGAIN from ΔOFFSET is the product of the temperature cycle and the field's
// variation, (T_s − T̄)·δq·GAIN·δG, ≈ 10⁻³ nT for δG = 10⁻⁵, beside the axis's whole thermal response through
// the lagged T_s (≈ 140 nT/°C on X and Z, a lag signature of ≈ 25 nT for τ = 600 s). Measured through the
// frame-level simulator and Comparison (docs/joint_fit.md, "A thermal lag"): with a lag of 300–900 s the
// data's δG was no closer to the truth than the lab's (rms 5·10⁻⁵ either way; on Z2 7·10⁻⁵ against the lab's
// 5·10⁻⁵, and with the true ΔGAIN equal to the lab's, smooth temperatures, no TMP noise and no clouds Z2's δG
// came out −0.7…+1.8·10⁻⁴ over 12 campaigns (rms 8·10⁻⁵)) while its σ said 2.5–4·10⁻⁵, and ΔOFFSET, which
// carries δG × |q̄|·GAIN/OFFSET (≈ 20–30), had 3σ 0.960 over 600 axis × campaign; the same campaigns without a
// lag are covered. Something in the lagged thermal response is mis-modelled at 10⁻³ of it (κ itself is off by
// ≈ 0.2 nT/°C, 3σ, on Z2 there), not found; the separation it drives is not used.
void keep_lab_gain_under_lag(SensorWork& w) {
  if (!w.o.lag_keeps_lab_gain || !w.active[kTau]) return;
  const double tau = w.theta(kTau);
  if (!(std::abs(tau) > 3 * std::sqrt(std::max(w.v(kTau, kTau), 0.0))) ||
      !(std::abs(tau) > w.o.lag_gain_min_s))
    return;
  bool moved = false;
  for (int c = 0; c < 3; ++c) {
    const JointFitAxisModel& m = w.ax[c];
    if (!w.active[static_cast<std::size_t>(kO + c)] || !w.active[static_cast<std::size_t>(kG + c)] ||
        m.offset_nt == 0)
      continue;
    Eigen::VectorXd a = Eigen::VectorXd::Zero(kK);
    a(kG + c) = 1;
    a(kO + c) = w.qbar[static_cast<std::size_t>(c)] * m.gain / m.offset_nt;
    Eigen::MatrixXd p = Eigen::MatrixXd::Identity(kK, kK);
    p.col(kG + c) -= a;
    w.theta -= w.theta(kG + c) * a;
    const double lab = w.lab.gain_drift_per_c[static_cast<std::size_t>(3 * w.s + c)];
    w.vstat = p * w.vstat * p.transpose();
    w.vsys = p * w.vsys * p.transpose() + lab * lab * a * a.transpose();
    moved = true;
  }
  if (!moved) return;
  w.v = w.vstat + w.vsys;
  w.out.covariance = w.v;
  w.out.covariance_statistical = w.vstat;
  w.out.covariance_systematic = w.vsys;
  w.out.notes.push_back(fmt::format(
      "a thermal lag is fitted (τ {:.0f} s): ΔGAIN stays the lab's and ΔOFFSET is read from each axis's "
      "total "
      "thermal coefficient, the lab's ΔGAIN σ in its systematic part (the data's separation of the two "
      "through a lagged sensor temperature is not trusted, docs/joint_fit.md)",
      tau));
}

// Robust span of T_s at τ̂ (2–98 %).
void final_span(SensorWork& w) {
  std::vector<double> tv;
  for (const Row& row : w.rows)
    tv.push_back(w.ts[row.k]);
  w.out.temperature_p02_c = percentile(tv, 0.02);
  w.out.temperature_p98_c = percentile(tv, 0.98);
  w.out.temperature_span_c = w.out.temperature_p98_c - w.out.temperature_p02_c;
}

// The factor on the statistical variance of a·θ for its effective count of days (Satterthwaite): with
// c_d = (a·u_d)² the days' shares of the jackknife variance, ν = (G − 1)/G·(Σ c_d)²/Σ c_d² (G − 1 when
// the days weigh alike, towards 1 when one day carries the estimate), the t quantile for ν in place of
// G − 1's. The rotation's information is the field's variation: after a storm's gated days the
// recovery's one or two days carry it, and a t for G − 1 made its σ too small (docs/joint_fit.md).
double dof_factor(const SensorWork& w, const Eigen::VectorXd& a) {
  if (w.uds.size() < 2 || !w.o.t_quantile) return 1;
  double s1 = 0, s2 = 0;
  for (const Eigen::VectorXd& u : w.uds) {
    const double c = std::pow(a.dot(u), 2);
    s1 += c, s2 += c * c;
  }
  if (!(s2 > 0)) return 1;
  const double g = static_cast<double>(w.uds.size());
  const double nu = std::clamp((g - 1) / g * s1 * s1 / s2, 1.0, g - 1);
  return std::pow(t_quantile_975(nu) / w.t_clusters, 2);
}

// Parameter k's estimate `value` with its statistical and systematic σ; effective_dof: the t for the days'
// effective count (dof_factor) in place of G − 1's. Used for the rotation and τ; ΔOFFSET keeps G − 1's:
// its information, the temperature cycle, is spread over the days, its coverage is met with it (2σ 0.992,
// 3σ 1.000, rms z 0.51) and the effective count would inflate it (rms z 0.44).
Uncertain unc(const SensorWork& w, int k, double value, bool effective_dof = false) {
  double f = 1;
  if (effective_dof) {
    Eigen::VectorXd a = Eigen::VectorXd::Zero(kK);
    a(k) = 1;
    f = dof_factor(w, a);
  }
  return make(value, w.vstat(k, k) * f, w.vsys(k, k));
}

// The linear combination a·θ's estimate `value` with its statistical and systematic σ.
Uncertain unc_lin(const SensorWork& w, const Eigen::VectorXd& a, double value) {
  return make(value, a.dot(w.vstat * a), a.dot(w.vsys * a));
}

// The verdict of axis c on ΔOFFSET and ΔGAIN, in words and numbers.
void axis_verdict(const SensorWork& w, int c, double sigma_g_data, JointFitAxisResult& a) {
  const JointFitAxisModel& m = w.ax[c];
  const auto i = static_cast<std::size_t>(3 * w.s + c);
  if (!w.span_ok) {
    a.verdict = fmt::format(
        "the temperature span ({:.2f} °C, 2–98 %) is below the {:.2f} °C needed: ΔOFFSET of {} stays the "
        "lab's",
        w.out.temperature_span_c, w.o.min_span_c, m.name);
  } else if (a.gain_separable) {
    a.verdict = fmt::format(
        "ΔOFFSET and ΔGAIN of {} are told apart (correlation {:.3f}; ΔGAIN from the data ± {:.1e} /°C, "
        "the lab's ± {:.1e})",
        m.name, a.offset_gain_correlation, sigma_g_data, w.lab.gain_drift_per_c[i]);
  } else {
    a.verdict = fmt::format(
        "ΔOFFSET and ΔGAIN of {} are {:.3f} correlated over this span: read the value as the axis's total "
        "thermal coefficient ({:+.3f} ± {:.3f} nT/°C); ΔOFFSET carries the lab's ΔGAIN σ ({:.1e} /°C) × "
        "|q̄|·GAIN/OFFSET ({:.1f}) as its systematic part",
        m.name, std::abs(a.offset_gain_correlation), a.thermal_nt_per_c.value, a.thermal_nt_per_c.sigma,
        w.lab.gain_drift_per_c[i], std::abs(w.qbar[static_cast<std::size_t>(c)] * m.gain / m.offset_nt));
  }
}

// Residual RMS (about the mean) of axis c before and after; returns the count of its rows.
double axis_rms(const SensorWork& w, int c, JointFitAxisResult& a) {
  const auto uc = static_cast<std::size_t>(c);
  double s1 = 0, s2 = 0, e1 = 0, e2 = 0, nn = 0;
  for (const Row& row : w.rows)
    if (std::isfinite(row.r[uc])) s1 += row.r[uc], s2 += row.r[uc] * row.r[uc], nn += 1;
  for (double e : w.resid[uc])
    e1 += e, e2 += e * e;
  a.rms_before_nt = std::sqrt(std::max(0.0, s2 / nn - (s1 / nn) * (s1 / nn)));
  a.rms_after_nt = std::sqrt(std::max(0.0, e2 / nn - (e1 / nn) * (e1 / nn)));
  a.scale_nt = w.scale[uc];
  return nn;
}

// Eq. 22 (erratum 5) of axis c on the same minutes (nn of them): output units r·g_lab(T).
void axis_eq22(const SensorWork& w, int c, double nn, JointFitAxisResult& a) {
  const auto uc = static_cast<std::size_t>(c);
  const JointFitAxisModel& m = w.ax[c];
  std::vector<std::pair<std::int64_t, std::pair<double, double>>> daily;
  double sum = 0, tsum = 0;
  for (const Row& row : w.rows) {
    if (!std::isfinite(row.r[uc])) continue;
    const double o = row.r[uc] * m.gain * row.w[uc];
    sum += o, tsum += w.ser.temp[row.k];
    const std::int64_t day = floor_div(w.mins[row.k].time, kNsPerDay);  // row.day is an hour when short
    if (daily.empty() || daily.back().first != day) daily.push_back({day, {0.0, 0.0}});
    daily.back().second.first += o;
    daily.back().second.second += 1;
  }
  const double mean_out = sum / nn, tmean = tsum / nn, dist = m.offset_reference_c - tmean;
  if (std::abs(dist) > 0.5 && m.offset_nt != 0) {
    const double per = m.offset_drift_per_c + ((m.offset_nt - mean_out) / m.offset_nt - 1) / dist;
    double var = 0;
    for (const auto& [day, q] : daily)
      var += std::pow(q.first / q.second - mean_out, 2);
    const double g = static_cast<double>(daily.size());
    var = g > 1 ? var / (g - 1) / g : 0;
    if (w.o.t_quantile) var *= std::pow(t_quantile_975(g - 1) / 1.959964, 2);
    const double w_bar = 1 - m.gain_drift_per_c * (tmean - m.gain_reference_c);
    const double thermal_at_mean =
        w.theta(kO + c) * m.offset_nt * (tmean - m.offset_reference_c) / (m.gain * w_bar);
    const double site = w.theta(kB + c) - thermal_at_mean;  // what Eq. 22 takes for drift
    const double k = 1 / (std::abs(m.offset_nt) * std::abs(dist));
    a.eq22_per_c = make(per, var * k * k, std::pow(site * m.gain * w_bar * k, 2));
  }
}

// Axis c's estimates: bias, ΔOFFSET, ΔGAIN, coil slope, κ, the data-only correlation, verdict, RMS, Eq. 22.
void axis_result(SensorWork& w, int c, const Eigen::VectorXd& dd, const Eigen::MatrixXd& cdata_s) {
  const Eigen::VectorXd& theta = w.theta;
  const auto uc = static_cast<std::size_t>(c);
  JointFitAxisResult& a = w.out.axes[uc];
  const JointFitAxisModel& m = w.ax[c];
  const auto i = static_cast<std::size_t>(3 * w.s + c);
  a.n = w.resid[uc].size();
  if (a.n == 0) return;
  a.mean_projection_nt = w.qbar[uc];
  a.bias_nt = unc(w, kB + c, theta(kB + c));
  a.offset_drift_per_c = unc(w, kO + c, m.offset_drift_per_c + theta(kO + c));
  a.gain_drift_per_c = unc(w, kG + c, m.gain_drift_per_c + theta(kG + c));
  a.coil_constant_per_c = unc(w, kC + c, m.coil_constant_per_c + theta(kC + c));
  Eigen::VectorXd lin = Eigen::VectorXd::Zero(kK);
  lin(kO + c) = m.offset_nt / m.gain;
  lin(kG + c) = -w.qbar[uc];
  lin(kC + c) = w.coilbar[uc] / m.gain;
  a.thermal_nt_per_c = unc_lin(w, lin, lin.dot(theta));
  const double so = cdata_s(kO + c, kO + c), sg = cdata_s(kG + c, kG + c);
  a.offset_gain_correlation = w.active[static_cast<std::size_t>(kO + c)] && so > 0 && sg > 0
                                  ? cdata_s(kO + c, kG + c) / std::sqrt(so * sg)
                                  : 0;
  const double sigma_g_data = sg > 0 ? std::sqrt(sg) * dd(kG + c) : kInf;
  a.gain_separable = std::abs(a.offset_gain_correlation) < w.o.separability_correlation &&
                     sigma_g_data < w.lab.gain_drift_per_c[i];
  axis_verdict(w, c, sigma_g_data, a);
  const double nn = axis_rms(w, c, a);
  axis_eq22(w, c, nn, a);
}

// The per-axis results, with the data-only correlation of δO and δG (H without the ΔGAIN prior).
void axis_results(SensorWork& w) {
  Eigen::MatrixXd hdata = w.hfull;
  for (int c = 0; c < 3; ++c)
    if (w.active[static_cast<std::size_t>(kG + c)]) hdata(kG + c, kG + c) -= w.lambda(kG + c, kG + c);
  const Eigen::VectorXd dd = hdata.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd hdata_s = dd.asDiagonal() * hdata * dd.asDiagonal();
  const Eigen::MatrixXd cdata_s = hdata_s.completeOrthogonalDecomposition().pseudoInverse();
  for (int c = 0; c < 3; ++c)
    axis_result(w, c, dd, cdata_s);
}

// Rotation and scale: F, its polar factors, E with its σ, the angles ω with their covariance; τ and clock.
void rotation_results(SensorWork& w) {
  JointFitSensorResult& out = w.out;
  const Eigen::VectorXd& theta = w.theta;
  Eigen::Matrix3d gm;
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k)
      gm(j, k) = theta(kM + 3 * j + k);
  out.response = (Eigen::Matrix3d::Identity() + gm).inverse() * out.configured;
  polar_decomposition(out.response, out.rotation, out.symmetric);
  out.scale_skew = 0.5 * (gm + gm.transpose());
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) {
      Eigen::VectorXd a = Eigen::VectorXd::Zero(kK);
      a(kM + 3 * j + k) += 0.5;
      a(kM + 3 * k + j) += 0.5;
      out.scale_skew_sigma(j, k) = std::sqrt(std::max(0.0, a.dot(w.v * a)));
    }
  const Eigen::Vector3d omega = rotation_log(out.rotation * out.configured.transpose());
  Eigen::MatrixXd lfull = Eigen::MatrixXd::Zero(3, kK);
  lfull.block(0, kM, 3, 9) = w.lmap;
  const Eigen::Matrix3d cst = lfull * w.vstat * lfull.transpose(), csy = lfull * w.vsys * lfull.transpose();
  out.angle_covariance_rad2 = cst + csy;
  for (int k = 0; k < 3; ++k)
    out.angle_deg[static_cast<std::size_t>(k)] =
        make(omega(k) * kDeg, cst(k, k) * kDeg * kDeg * dof_factor(w, lfull.row(k).transpose()),
             csy(k, k) * kDeg * kDeg);
  out.rotation_difference_deg = omega.norm() * kDeg;
  out.tau_s =
      w.active[kTau] ? unc(w, kTau, theta(kTau), true) : make(0, 0, w.o.tau_prior_s * w.o.tau_prior_s);
  out.clock_s = unc(w, kClock, theta(kClock));
  if (out.short_campaign) {
    // Not proven by coverage over short campaigns (JointFitCoverage.ShortCampaignsAcrossTheConfounders: the
    // angles' 2σ coverage 0.83; the clock's 2σ 0.92 with a sensor's error up to 3.4 s): values kept, σ not
    // assessed (NaN), said in the notes.
    for (Uncertain& a : out.angle_deg)
      a.sigma = a.statistical = a.systematic = kNaN;
    out.tau_s.sigma = out.tau_s.statistical = out.tau_s.systematic = kNaN;
    out.clock_s.sigma = out.clock_s.statistical = out.clock_s.systematic = kNaN;
    out.scale_skew_sigma.setConstant(kNaN);
  }
}

// Scalar check: |U⁻¹·p| − F, before and after the thermal terms.
void scalar_check(SensorWork& w) {
  const Eigen::VectorXd& theta = w.theta;
  const std::vector<double>& ts = w.ts;
  const JointFitAxisModel* ax = w.ax;
  const Eigen::Matrix3d uinv = w.u.inverse();
  double n = 0, sb = 0, sbb = 0, sa = 0, saa = 0, st = 0, stt = 0, stb = 0, sta = 0;
  for (const Row& row : w.rows) {
    const JointFitMinute& m = w.mins[row.k];
    Eigen::Vector3d p(row.p[0], row.p[1], row.p[2]);
    if (!p.allFinite()) continue;
    const double f = std::isfinite(m.reference_f) ? m.reference_f : m.reference.norm();
    Eigen::Vector3d pc = p;
    for (int c = 0; c < 3; ++c) {
      const JointFitAxisModel& am = ax[c];
      const auto uc = static_cast<std::size_t>(c);
      double xo, xg, xc;
      regressors(ax, row, c, ts[row.k], xo, xg, xc);
      const double gw = am.gain * row.w[uc];
      const double lab_sens =
          (am.offset_nt * am.offset_drift_per_c - am.gain * am.gain_drift_per_c * row.q[uc] +
           am.coil_constant_per_c * row.coil[uc]) /
          gw;
      pc(c) -= theta(kO + c) * (xo - w.co[uc]) + theta(kG + c) * (xg - w.cg[uc]) +
               theta(kC + c) * (xc - w.cc[uc]) + lab_sens * (ts[row.k] - w.ser.temp[row.k]);
    }
    const double before = (uinv * p).norm() - f, after = (uinv * pc).norm() - f;
    const double tt = ts[row.k] - w.tbar;
    n += 1, sb += before, sbb += before * before, sa += after, saa += after * after;
    st += tt, stt += tt * tt, stb += tt * before, sta += tt * after;
  }
  ScalarCheck& sc = w.out.scalar;
  if (n > 2) {
    sc.valid = true;
    sc.n = static_cast<std::size_t>(n);
    sc.mean_before_nt = sb / n;
    sc.rms_before_nt = std::sqrt(std::max(0.0, sbb / n - sc.mean_before_nt * sc.mean_before_nt));
    sc.mean_after_nt = sa / n;
    sc.rms_after_nt = std::sqrt(std::max(0.0, saa / n - sc.mean_after_nt * sc.mean_after_nt));
    const double vt = stt - st * st / n;
    if (vt > 0) {
      sc.slope_before_nt_per_c = (stb - st * sb / n) / vt;
      sc.slope_after_nt_per_c = (sta - st * sa / n) / vt;
    }
  }
}

// Notes: strongly correlated pairs (total covariance), then the verdicts of the non-separable axes.
void correlation_notes(SensorWork& w) {
  JointFitSensorResult& out = w.out;
  const Eigen::MatrixXd& v = w.v;
  const std::array<bool, kK>& active = w.active;
  for (int p = 0; p < kK; ++p)
    for (int q = p + 1; q < kK; ++q) {
      if (!active[static_cast<std::size_t>(p)] || !active[static_cast<std::size_t>(q)] || p < kO) continue;
      const double rho = v(p, q) / std::sqrt(v(p, p) * v(q, q));
      if (std::abs(rho) > w.o.separability_correlation && !(p >= kO && p < kO + 3 && q == p + 3))
        out.notes.push_back(
            fmt::format("{} and {} are {:.3f} correlated over this span: only their combination "
                        "is determined",
                        out.parameter_names[static_cast<std::size_t>(p)],
                        out.parameter_names[static_cast<std::size_t>(q)], rho));
    }
  for (const JointFitAxisResult& a : out.axes)
    if (!a.gain_separable && !a.verdict.empty()) out.notes.push_back(a.verdict);
  if (out.short_campaign)
    out.notes.push_back(fmt::format(
        "{} day(s) of minutes, fewer than the {} that daily clusters need: the statistical σ is from hourly "
        "blocks (Bartlett kernel over {} h) with a t factor for {} degrees of freedom; the rotation, τ and "
        "the "
        "clock are not assessed over so short a span (their σ: none)",
        out.days, w.o.min_days, w.o.short_bandwidth_h,
        std::max<std::size_t>(1, w.scores.size() / std::max<std::size_t>(w.o.short_bandwidth_h, 1))));
}

// The minutes whose T_s the minute series cannot resolve at τ̂: where the lag of the straight line between
// minutes and the lag of the cubic through them differ by more than lag_resolution_nt through the axes'
// thermal sensitivity (a cloud's onset: the 1 Hz temperature bends within a minute, the minutes alias it,
// and the error of T_s, ≈ 140 nT/°C × 10⁻³ °C on X and Z, is larger than the ΔGAIN signal the temperature
// cycle times the field variation carries, ≈ 0.02 nT). Empty when τ̂ ≤ 0 or the fit did not run.
std::vector<bool> lag_unresolved(const SensorWork& w) {
  std::vector<bool> flag;
  if (!w.out.valid || !w.active[kTau] || !(w.theta(kTau) > 0)) return flag;
  double sens = 0;
  for (int c = 0; c < 3; ++c) {
    const JointFitAxisModel& a = w.ax[c];
    const auto uc = static_cast<std::size_t>(c);
    sens = std::max(sens,
                    std::abs(a.offset_nt * a.offset_drift_per_c - a.gain * a.gain_drift_per_c * w.qbar[uc]) /
                        std::abs(a.gain));
  }
  std::vector<double> lin, cub;
  lag_series(w.ser.temp, w.ser.t, w.theta(kTau), w.ser.slope, lin, false);
  lag_series(w.ser.temp, w.ser.t, w.theta(kTau), w.ser.slope, cub, true);
  flag.assign(w.n_all, false);
  std::size_t count = 0;
  for (std::size_t k = 0; k < w.n_all; ++k)
    if (std::isfinite(lin[k]) && std::isfinite(cub[k]) &&
        std::abs(lin[k] - cub[k]) * sens > w.o.lag_resolution_nt)
      flag[k] = true, ++count;
  if (count == 0) flag.clear();
  return flag;
}

// One sensor's whole fit, step by step; out.valid only when every step ran (else out.reason says why).
void fit_sensor(SensorWork& w, std::size_t gravity_spikes) {
  JointFitSensorResult& out = w.out;
  out.gravity_spikes = gravity_spikes;
  for (int k = 0; k < kK; ++k)
    out.parameter_names.push_back(param_name(k, w.s));
  for (int c = 0; c < 3; ++c)
    out.axes[static_cast<std::size_t>(c)].axis = w.ax[c].name;
  temperature_series(w);
  if (!collect_rows(w)) return;
  if (!centre_rows(w)) return;
  centring_means(w);
  active_and_priors(w);
  gravity_constraint(w);
  gauss_newton(w);
  covariance(w);
  keep_lab_gain_under_lag(w);
  final_span(w);
  axis_results(w);
  rotation_results(w);
  scalar_check(w);
  correlation_notes(w);
  out.valid = true;
}

// Σ_i Σ_j k(t_i − t_j)·a_i·b_j over two sensors' cluster shifts, k the Bartlett kernel over `bandwidth`
// clusters (0: the same cluster only), as the statistical covariance of each sensor is made: with both
// the same function of the same clusters the 2×2 covariance is a Gram matrix (never indefinite).
double kernel_cross(const std::vector<std::pair<std::int64_t, double>>& a,
                    const std::vector<std::pair<std::int64_t, double>>& b, std::int64_t bandwidth) {
  double sum = 0;
  std::size_t j0 = 0;
  for (const auto& [ta, ua] : a) {
    while (j0 < b.size() && b[j0].first < ta - bandwidth)
      ++j0;
    for (std::size_t j = j0; j < b.size() && b[j].first <= ta + bandwidth; ++j) {
      const auto lag = static_cast<double>(std::abs(b[j].first - ta));
      sum += (1 - lag / static_cast<double>(bandwidth + 1)) * ua * b[j].second;
    }
  }
  return sum;
}

// The clock, combined over the sensors (combine_clocks with their statistical cross-covariance from the
// shared clusters).
void combine_clock(const std::array<SensorFit, 2>& fits, JointFitResult& res) {
  std::vector<int> ok;
  for (int s = 0; s < 2; ++s)
    if (fits[static_cast<std::size_t>(s)].out.valid) ok.push_back(s);
  if (ok.size() == 1) {
    res.clock_s = fits[static_cast<std::size_t>(ok[0])].out.clock_s;
    res.clock_combination.note =
        fmt::format("the clock is sensor {}'s alone (the other sensor's fit is not valid)", ok[0] + 1);
  } else if (ok.size() == 2) {
    const SensorFit &a = fits[0], &b = fits[1];
    // Both sensors' clusters are of one kind (days, or hours of a short campaign) unless their fits
    // took different paths; then no cross term can be formed and the clock is not assessed.
    const bool same_kind = a.out.short_campaign == b.out.short_campaign;
    const double caa = kernel_cross(a.clock_shift, a.clock_shift, a.bandwidth) * a.cr;
    const double cbb = kernel_cross(b.clock_shift, b.clock_shift, b.bandwidth) * b.cr;
    const double cab =
        same_kind ? kernel_cross(a.clock_shift, b.clock_shift, a.bandwidth) * std::sqrt(a.cr * b.cr) : 0.0;
    Eigen::Matrix2d vs;
    vs << caa, cab, cab, cbb;
    const bool assessed = same_kind && !a.out.short_campaign;
    res.clock_s = combine_clocks({a.out.clock_s.value, b.out.clock_s.value}, vs,
                                 {std::sqrt(a.out.covariance_systematic(kClock, kClock)),
                                  std::sqrt(b.out.covariance_systematic(kClock, kClock))},
                                 assessed, res.clock_combination);
  }
}

}  // namespace

JointFitResult JointFit::result(const std::function<void()>& progress) const {
  JointFitResult res;
  const std::size_t n_all = minutes_.size() - head_;
  const JointFitMinute* mins = minutes_.data() + head_;
  res.minutes = n_all;
  std::vector<bool> gated(n_all, false);
  std::vector<Eigen::Vector3d> bdot(n_all, Eigen::Vector3d::Zero());
  gate_minutes(mins, n_all, o_.disturbed_rate_nt_per_min, gated, bdot, res.disturbed_minutes);
  std::vector<bool> gravity_ok(n_all, false);
  std::size_t gravity_spikes = 0;
  screen_gravity(mins, n_all, gravity_ok, gravity_spikes);
  const Eigen::Matrix<double, 3, 9> lmap = omega_map();
  std::array<SensorFit, 2> fits;
  for (int s = 0; s < 2; ++s) {
    auto& fit = fits[static_cast<std::size_t>(s)];
    std::vector<bool> unresolved;
    {
      SensorWork w(s, mins, n_all, model_, lab_, o_, lmap, gated, gravity_ok, bdot, fit);
      w.progress = &progress;
      fit_sensor(w, gravity_spikes);
      unresolved = lag_unresolved(w);
    }
    if (unresolved.empty()) continue;
    // Again without the minutes whose T_s the minutes cannot resolve (counted in gated_minutes). When they
    // are more than a quarter of the rows, it is the TMP minutes' noise, not their curvature, that the
    // cubic and the line disagree on: the first pass stands.
    std::vector<bool> gated_s = gated;
    std::size_t removed = 0;
    for (std::size_t k = 0; k < n_all; ++k)
      if (unresolved[k] && !gated_s[k]) gated_s[k] = true, ++removed;
    if (4 * removed > fit.out.n) continue;
    fit = SensorFit{};
    SensorWork w(s, mins, n_all, model_, lab_, o_, lmap, gated_s, gravity_ok, bdot, fit);
    w.progress = &progress;
    fit_sensor(w, gravity_spikes);
    fit.out.lag_unresolved_minutes = removed;
  }
  combine_clock(fits, res);
  res.sensor[0] = std::move(fits[0].out);
  res.sensor[1] = std::move(fits[1].out);
  return res;
}

Uncertain combine_clocks(const std::array<double, 2>& x, const Eigen::Matrix2d& statistical,
                         const std::array<double, 2>& systematic_sigma, bool assessed,
                         ClockCombination& how) {
  how = ClockCombination{};
  how.combined = true;
  const Eigen::Matrix2d vs = 0.5 * (statistical + statistical.transpose());
  const double sa = systematic_sigma[0], sb = systematic_sigma[1];
  Eigen::Matrix2d vy;  // fully correlated: for weights in [0, 1] the largest it can be
  vy << sa * sa, sa * sb, sa * sb, sb * sb;
  const Eigen::Matrix2d v = vs + vy;
  how.correlation = v(0, 1) / std::sqrt(v(0, 0) * v(1, 1));
  // The consistency of the two: their difference against its σ.
  const double d = x[0] - x[1];
  const double var_d_stat = vs(0, 0) + vs(1, 1) - 2 * vs(0, 1), var_d_sys = (sa - sb) * (sa - sb);
  const double var_d = std::max(0.0, var_d_stat + var_d_sys);
  how.difference_s = make(d, var_d_stat, var_d_sys);
  const double z = var_d > 0 ? std::abs(d) / std::sqrt(var_d) : (d == 0 ? 0.0 : kInf);
  // Beyond its σ: an error of each sensor that the fit does not have (the common ones cancel in d), each
  // sensor's taken as independent and of one size s, 2s² = d² − σ_d² (the method of moments).
  const double excess = std::max(0.0, (d * d - var_d) / 2);
  how.between_sensor_s = std::sqrt(excess);
  const Eigen::Matrix2d vt = v + excess * Eigen::Matrix2d::Identity();
  const double den = vt(0, 0) + vt(1, 1) - 2 * vt(0, 1);
  how.gls_weight_2 = den > 0 ? (vt(0, 0) - vt(0, 1)) / den : 0.5;
  // Within [0, 1]: the variance is convex in the weight, so the constrained optimum is the clipped one.
  const double w2 = std::clamp(how.gls_weight_2, 0.0, 1.0);
  how.weights = {1 - w2, w2};
  const Eigen::Vector2d wv(1 - w2, w2);
  const Eigen::Matrix2d vsys = vy + excess * Eigen::Matrix2d::Identity();
  Uncertain u = make(wv.dot(Eigen::Vector2d(x[0], x[1])), wv.dot(vs * wv), wv.dot(vsys * wv));
  std::string note =
      fmt::format("the clock of both sensors: sensor 1 {:+.2f} s, sensor 2 {:+.2f} s", x[0], x[1]);
  if (!assessed) {
    note += fmt::format(
        ": not assessed over so short a span (σ none); the value is their combination with weights {:.2f}, "
        "{:.2f}, within [0, 1]",
        1 - w2, w2);
    u.sigma = u.statistical = u.systematic = kNaN;
    how.difference_s.sigma = how.difference_s.statistical = how.difference_s.systematic = kNaN;
    how.note = note;
    return u;
  }
  note +=
      fmt::format(", their difference {:+.2f} ± {:.2f} s ({:.1f}σ; the correlation of their errors {:.3f})",
                  d, std::sqrt(var_d), z, how.correlation);
  if (z > 2)
    note += fmt::format(
        "; they disagree beyond the σ of their difference: at least one sensor has a clock error its σ does "
        "not hold, so each is given an extra ±{:.2f} s (the spread the difference shows) before they are "
        "combined",
        how.between_sensor_s);
  else if (excess > 0)
    note += fmt::format("; each is given an extra ±{:.2f} s for the spread of the difference beyond its σ",
                        how.between_sensor_s);
  if (how.gls_weight_2 < 0 || how.gls_weight_2 > 1)
    note += fmt::format(
        "; their least-variance weights ({:+.2f}, {:+.2f}) fall outside [0, 1] and would put the clock "
        "outside both values: sensor {}'s clock is taken alone, with its own σ",
        1 - how.gls_weight_2, how.gls_weight_2, w2 > 0.5 ? 2 : 1);
  else
    note += fmt::format("; weights {:.2f}, {:.2f}", 1 - w2, w2);
  how.note = note;
  return u;
}

}  // namespace moura
