// The joint fit of issue 16: one robust least-squares system per sensor, on the aligned minutes, for
// everything a week of minute data can tell about the instrument against an observatory, each estimate
// with an honest uncertainty (statistical from day-long clusters, systematic from the lab values), and
// words where two terms cannot be told apart. Pure and deterministic; wired into Comparison
// (ComparisonOutputs::joint_fit), which `moura compare` and the live service run.
//
// ── What is observable (physics) ─────────────────────────────────────────────────────────────────
// Axis i (component c of sensor s), p_i the projection the calibrator made with the LAB values
// (Eq. 18 inverted, coil removed), T the sensor's TMP reading, T_s the magnetoresistor's own
// temperature, q_i = u_i·B_box the true projection, g(T) = GAIN·(1 − ΔGAIN·(T − T_G)),
// h(T) = OFFSET·ΔOFFSET·(T − T_OFF), w = g_lab(T)/GAIN. Exactly (no coil; the coil adds
// (C_true(T_s) − C_lab(T))·coil/g_lab):
//   p_i − q_i = { −GAIN·δG·(T_s − T_G)·q_i + OFFSET·δO·(T_s − T_OFF)                 (lab errors)
//                 + (OFFSET·ΔOFFSET_lab − GAIN·ΔGAIN_lab·q_i)·(T_s − T) } / g_lab(T)   (thermal lag)
//   δO = ΔOFFSET_true − ΔOFFSET_lab, δG = ΔGAIN_true − ΔGAIN_lab.
// The field: B_box = M0ᵀ·(I + G)·B_site, M0 the CONFIGURED box→station matrix of the minute, G a
// general 3×3 (rotation error, scale per direction, non-orthogonality; exactly linear), and
// B_site = B_ref(t − Δt) + d: the observatory's field, the clock offset Δt, a constant site difference d
// (crust, baselines). So, with v_i = M0·u_i the axis in the station frame,
//   r_i = p_i − u_i·M0ᵀ·B_ref = b_i + v_iᵀ·G·(B_ref − B̄ − Δt·Ḃ_ref) − Δt·v_i·Ḃ_ref + thermal_i + noise
//   (to first order in Δt: the clock's regressor is −v_iᵀ·(I + G)·Ḃ_ref).
// • d, the constant part of G·B̄ and of the thermal terms, and the reference's baseline are one number
//   per axis: the bias b_i. The rotation (and scale) is therefore seen ONLY through the field's
//   VARIATIONS (Sq, storms, pulsations: tens of nT against ≈ 45 000 nT) and through gravity.
// • G's 9 entries are told apart when the variations span three directions (Sq does: X, Y and Z vary
//   with different daily shapes). A rotation-only fit is pulled by any scale difference, so G is
//   always fitted in full; its symmetric part E = (G + Gᵀ)/2 carries a prior N(0, σ_E²) (default 3 %)
//   that only matters where the variations do not determine it. The rotation is reported as the
//   polar factor R of the box→station response F = (I + G)⁻¹·M0 = R·S, S symmetric beside it.
//   Small angles ω about north, east, down: R·M0ᵀ = exp([ω]×), to first order ω = −vee(skew G).
// • Gravity: the accelerometer's down direction g_box must map to (0, 0, 1): [ω]×·(M0·g_box) =
//   e_z − M0·g_box, the two tilt angles, with σ_g² = σ_alignment² + (accelerometer zero drift ·
//   |T̄ − T_ref,acc|)². It says nothing about the angle about the vertical (the field's H variation does).
// • ΔOFFSET: through the temperature cycle, regressor OFFSET·(T_s − T̄)/(GAIN·w). ΔGAIN: through
//   (T_s − T̄)·q_i, and q_i ≈ its mean (variations are 10⁻³ of it), so the two columns are almost
//   collinear (typically |ρ| > 0.99): the data give the axis's TOTAL thermal coefficient
//   κ_i = OFFSET·δO/GAIN − δG·q̄_i (nT/°C), not each part. δG therefore carries the lab's prior
//   N(0, σ_ΔGAIN²) (Table 5: ±4…9·10⁻⁵ /°C); through the collinearity it aliases into ΔOFFSET by
//   |q̄|·GAIN/OFFSET (≈ 20–30 on X and Z), which is the systematic part of ΔOFFSET's σ. When the data
//   do separate them (a large storm, a field far from the axis' mean), the prior stops mattering by
//   itself. The verdict says which, in words and numbers.
// • τ (per sensor): T_s is a first-order lag of T (τ > 0: the sensor lags its TMP; τ < 0: the TMP lags
//   the sensor, T_s = T + |τ|·dT/dt). Seen through dT/dt (the daily cycle, cloud steps) times the
//   axis' whole thermal sensitivity; nonlinear: Gauss–Newton on the exact lag filter.
// • The clock offset Δt: through −v_iᵀ·(I + G)·Ḃ_ref, nearly orthogonal to the rest; quiet data tell little.
// • Scalar check: |U⁻¹·p| − F_ref does not depend on the attitude. Reported, before and after the
//   thermal correction. It is not added to the system: when F is computed from the same X Y Z it is
//   the same data counted twice (an independent scalar instrument would earn its own rows: phase 2).
//
// ── Estimation ────────────────────────────────────────────────────────────────────────────────────
// Parameters per sensor (23): b (3), δO (3), δG (3), δC (3, coil slope; only for axes whose coil was
// engaged), G (9, row major), Δt, τ. Gauss–Newton with iteratively re-weighted least squares: Huber
// weights (k = 1.345) on each axis's residuals scaled by 1.4826·MAD, re-estimated each iteration,
// to convergence. Priors (lab values with their σ, gravity, σ_E, weak ones on τ and Δt) enter as
// pseudo-observations Λ. Memory: the minutes of the window (window_days), ≈ 300 bytes each.
// Covariance (θ̂ − θ ≈ H⁻¹·(Σ scores − Λ·(θ − θ₀)), H = Σ JᵀWJ/s² + Λ):
//   statistical  V_stat = c·H⁻¹·(Σ_days g_d·g_dᵀ)·H⁻¹ (daily clusters; c = G/(G−1)·(N−1)/(N−K), then
//                × (t_{G−1; 0.975}/1.96)² so that ±2σ is a 95 % interval with few days),
//   systematic   V_sys = H⁻¹·Λ·H⁻¹ (each lab value's σ propagated through its aliasing),
//   total        V = V_stat + V_sys.
// Gating: minutes the caller flags (open storm events, disturbed hours) and hours in which any
// reference component moves faster than disturbed_rate_nt_per_min are kept out; TMP and the
// accelerometer are screened for spikes (Hampel, ±7 min); the temperature span is the 2nd–98th
// percentile range of T_s.
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "core/time.hpp"

namespace moura {

// The lab model the calibrator applied to one axis (Table 5, Table 11 fit).
struct JointFitAxisModel {
  std::string name = "X1";
  double gain = 1, gain_drift_per_c = 0, gain_reference_c = 25;
  double offset_nt = 0, offset_drift_per_c = 0, offset_reference_c = 18;
  double coil_constant = 1, coil_constant_per_c = 0, coil_reference_c = 25;
};

struct JointFitModel {
  std::array<JointFitAxisModel, 6> axis{};  // X1 Y1 Z1 X2 Y2 Z2
  std::array<Eigen::Matrix3d, 2> axes{Eigen::Matrix3d::Identity(),
                                      Eigen::Matrix3d::Identity()};  // U_s, row = u
};

// The 1σ uncertainties of the lab values (new configuration keys in phase 2).
struct LabUncertainty {
  // Table 5's ± on ΔGAIN, per axis (1/°C).
  std::array<double, 6> gain_drift_per_c{5e-5, 7e-5, 4e-5, 5e-5, 9e-5, 6e-5};
  std::array<double, 6> coil_constant_per_c{2e-5, 2e-5, 2e-5, 2e-5, 2e-5, 2e-5};  // Table 11 fit slope
  double accelerometer_zero_drift_g_per_c = 5e-4;  // a datasheet-order 0 g tempco: set the unit's
  double accelerometer_reference_c = 25;           // where the tilt fit (Table 8) was made
  double gravity_alignment_deg = 0.5;              // accelerometer ↔ box alignment
};

struct JointFitOptions {
  double window_days = 14;
  std::size_t min_days = 3;        // daily clusters needed for a standard error
  std::size_t min_minutes = 1440;  // per sensor
  // A short campaign (short_min_days ≤ days < min_days, at least short_min_minutes rows): fitted all the
  // same, its statistical covariance from hourly blocks with a Bartlett kernel of short_bandwidth_h hours
  // (HAC) instead of the daily clusters, × (t_{hours/bandwidth; 0.975}/1.96)²; the result says so
  // (short_campaign, notes). short_min_days = min_days (the default) declines as before.
  std::size_t short_min_days = 3;
  std::size_t short_min_minutes = 720;
  std::size_t short_bandwidth_h = 6;
  double min_span_c = 2;  // robust (2–98 %) span of T_s for ΔOFFSET
  double huber_k = 1.345;
  int max_iterations = 60;
  double disturbed_rate_nt_per_min = 5;  // an hour with a faster reference minute is left out
  double scale_skew_prior = 0.03;        // σ_E
  double tau_prior_s = 3600;
  double clock_prior_s = 300;
  // The minute filter bins frames into whole seconds (nearest): at 1 Hz the minutes carry the clock offset
  // rounded to this, an error uniform over ±quantum/2, σ = quantum/√12, systematic and common to both
  // sensors.
  double clock_quantum_s = 1;
  bool t_quantile = true;
  // A minute whose T_s the minute series cannot resolve (the lag of the straight line and of the cubic
  // between minutes differ by more than this through the axes' thermal sensitivity) is left out.
  double lag_resolution_nt = 0.005;
  // With a fitted lag (|τ̂| > 3σ and > lag_gain_min_s), ΔGAIN stays the lab's (lab σ) and ΔOFFSET is read
  // from the axis's total thermal coefficient alone (keep_lab_gain_under_lag in joint_fit.cpp). Comparison
  // sets it: through the frame-level simulator the data's separation of the two under a lag is biased. The
  // minute-level forward model of the tests (exact point minutes) does not show it and keeps the default.
  bool lag_keeps_lab_gain = false;
  double lag_gain_min_s = 30;
  double separability_correlation = 0.95;  // |ρ(δO, δG)| above this: not separable
  std::size_t long_run_lags = 360;         // minutes of the residuals' long-run variance (Bartlett)
};

// One aligned minute. NaN where absent.
struct JointFitMinute {
  TimeNs time = 0;
  std::array<double, 6> projection{};  // p_i made with the lab values (nT)
  std::array<double, 6> coil{};        // commanded coil field (nT), 0 when off
  double tmp1 = 0, tmp2 = 0;           // TMP readings (°C)
  Eigen::Vector3d down_box{0, 0, 0};   // gravity direction in the box (any length; NaN/0: none)
  Eigen::Matrix3d box_to_station = Eigen::Matrix3d::Identity();  // configured M0
  Eigen::Vector3d reference{0, 0, 0};                            // X Y Z (nT)
  double reference_f = 0;                                        // F (nT); NaN: |X Y Z| is used
  bool disturbed = false;  // the caller's gate (open storm event, disturbed hour)
};

// An estimate with its 1σ: total = √(statistical² + systematic²).
struct Uncertain {
  double value = 0, sigma = 0, statistical = 0, systematic = 0;
};

struct JointFitAxisResult {
  std::string axis;
  Uncertain bias_nt;                   // r at T̄ and the mean field (site difference + thermal at T̄)
  Uncertain offset_drift_per_c;        // the adopted ΔOFFSET (lab + δO)
  Uncertain gain_drift_per_c;          // ΔGAIN (lab + δG): the lab's unless the data separate it
  Uncertain thermal_nt_per_c;          // κ = OFFSET·δO/GAIN − δG·q̄ (+ coil): what the data see
  Uncertain coil_constant_per_c;       // lab + δC (only when the coil was engaged)
  double offset_gain_correlation = 0;  // of δO and δG from the data alone
  bool gain_separable = false;
  std::string verdict;
  Uncertain eq22_per_c;  // Eq. 22 on the same minutes; systematic: the site difference it takes for drift
  double mean_projection_nt = 0;               // q̄
  double scale_nt = 0;                         // 1.4826·MAD of the final residuals
  double rms_before_nt = 0, rms_after_nt = 0;  // about the mean
  std::size_t n = 0;
};

struct ScalarCheck {
  bool valid = false;
  std::size_t n = 0;
  double mean_before_nt = 0, rms_before_nt = 0, slope_before_nt_per_c = 0;
  double mean_after_nt = 0, rms_after_nt = 0, slope_after_nt_per_c = 0;  // thermal terms corrected
};

struct JointFitSensorResult {
  bool valid = false;
  std::string reason;
  std::array<JointFitAxisResult, 3> axes{};
  Eigen::Matrix3d configured = Eigen::Matrix3d::Identity();  // M0 (mean, projected on a rotation)
  Eigen::Matrix3d response = Eigen::Matrix3d::Identity();    // F = (I + G)⁻¹·M0, box → station
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();    // R, polar factor of F
  Eigen::Matrix3d symmetric = Eigen::Matrix3d::Identity();   // S (box frame), F = R·S
  Eigen::Matrix3d scale_skew = Eigen::Matrix3d::Zero();      // E = sym(G), station frame
  Eigen::Matrix3d scale_skew_sigma = Eigen::Matrix3d::Zero();
  std::array<Uncertain, 3> angle_deg{};  // ω about north, east, down: R·M0ᵀ = exp([ω]×)
  Eigen::Matrix3d angle_covariance_rad2 = Eigen::Matrix3d::Zero();
  double rotation_difference_deg = 0;  // |ω|
  Uncertain tau_s, clock_s;
  double gravity_sigma_deg = 0;  // the gravity constraint's σ (∞ without an accelerometer)
  bool used_gravity = false;
  ScalarCheck scalar;
  double temperature_mean_c = 0, temperature_p02_c = 0, temperature_p98_c = 0, temperature_span_c = 0;
  std::size_t n = 0, days = 0, gated_minutes = 0, tmp_spikes = 0, gravity_spikes = 0;
  std::size_t lag_unresolved_minutes = 0;  // of gated_minutes: T_s not resolved by the minutes (a cloud)
  int iterations = 0;
  bool converged = false;
  bool short_campaign = false;     // fewer than min_days: statistical σ from hourly blocks (HAC)
  std::vector<std::string> notes;  // non-separable pairs, in words and numbers
  std::vector<std::string> parameter_names;
  Eigen::MatrixXd covariance;  // total, over parameter_names (inactive ones: zero rows)
  Eigen::MatrixXd covariance_statistical, covariance_systematic;
};

// How the two sensors' clocks were combined (combine_clocks; docs/joint_fit.md, "The clock").
struct ClockCombination {
  bool combined = false;   // both sensors valid (else the one valid sensor's clock is taken as it is)
  Uncertain difference_s;  // sensor 1 − sensor 2, σ of the difference (their common errors cancel in it)
  std::array<double, 2> weights{1, 0};  // the weights used: each in [0, 1], summing to 1
  double gls_weight_2 = 0;  // sensor 2's least-variance (GLS) weight before it is kept within [0, 1]
  double correlation = 0;   // of the two clocks' errors (total covariance, before any between-sensor term)
  double between_sensor_s = 0;  // the per-sensor σ added where the difference exceeds its σ (0: none)
  std::string note;             // in words and numbers: the difference, the weights, what was done
};

// Combines two clock estimates x (sensor 1, sensor 2) with their statistical covariance (2×2, from the
// shared clusters) and each one's systematic σ (taken as fully correlated between the sensors: for
// weights in [0, 1] that is the largest variance it can give). The difference x₁ − x₂ is tested against
// its σ; where it exceeds it, each sensor gets an extra independent σ s with 2s² = d² − σ_d² (the spread
// the difference shows beyond its σ, in the systematic part). The least-variance weights are then kept
// within [0, 1]: the combination never lies outside both values (where the optimum is outside, the
// sensor with the smaller variance is taken alone, with its own σ). `assessed` false: the value as above,
// every σ NaN. The weights are continuous in the inputs.
Uncertain combine_clocks(const std::array<double, 2>& x, const Eigen::Matrix2d& statistical,
                         const std::array<double, 2>& systematic_sigma, bool assessed, ClockCombination& how);

struct JointFitResult {
  std::array<JointFitSensorResult, 2> sensor{};
  Uncertain clock_s;                   // both sensors combined (combine_clocks, the shared clusters)
  ClockCombination clock_combination;  // how
  std::size_t minutes = 0, disturbed_minutes = 0;
};

class JointFit {
 public:
  explicit JointFit(JointFitModel model, LabUncertainty lab = {}, JointFitOptions options = {});
  // In time order (one per minute; a repeated minute replaces nothing, it is ignored).
  void push(const JointFitMinute& m);
  // `progress`, when given, is called after every Gauss–Newton step of every sensor's fit: a long fit
  // (a 14-day window, a fit slow to converge) lets its caller show that it is alive (the service's
  // watchdog beat). It sees nothing of the fit and changes nothing of its result.
  JointFitResult result(const std::function<void()>& progress = {}) const;
  // The minutes held: the window's, and those that left it until they are an eighth of it (at least a
  // day's), dropped then at once.
  std::size_t stored() const { return minutes_.size(); }
  // The minutes in the window, oldest first. Checkpoints (fusion/comparison.hpp): pushed again, in order,
  // into a JointFit made from the same model and options, they give one whose result() is the same.
  std::span<const JointFitMinute> window() const {
    return {minutes_.data() + head_, minutes_.size() - head_};
  }

 private:
  JointFitModel model_;
  LabUncertainty lab_;
  JointFitOptions o_;
  std::vector<JointFitMinute> minutes_;  // the window, oldest first
  std::size_t head_ = 0;                 // minutes_[head_...] are in the window
};

// Polar decomposition F = R·S (R a rotation, S symmetric positive semi-definite), via the SVD.
void polar_decomposition(const Eigen::Matrix3d& f, Eigen::Matrix3d& rotation, Eigen::Matrix3d& symmetric);
// ω with exp([ω]×) = R (axis × angle, radians).
Eigen::Vector3d rotation_log(const Eigen::Matrix3d& r);
// Huber IRLS fit of y = X·β with a MAD scale re-estimated each iteration, to convergence (for tests and
// small problems). Returns β; `scale` the final 1.4826·MAD, `iterations` the count.
Eigen::VectorXd huber_irls(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, double k, double& scale,
                           int& iterations, int max_iterations = 100);
// The two-sided 97.5 % quantile of Student's t with `dof` degrees of freedom.
double t_quantile_975(double dof);

}  // namespace moura
