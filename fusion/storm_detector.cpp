#include "fusion/storm_detector.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <numbers>
#include <utility>

#include "core/enum_names.hpp"

namespace moura {

namespace {

constexpr double kSecPerDay = 86400.0;
constexpr TimeNs kMedianGap = 10 * kNsPerMinute;  // a longer gap restarts the median
constexpr TimeNs kScWindow = 5 * kNsPerMinute;    // a commencement is a rise of minutes
constexpr TimeNs kHour = 60 * kNsPerMinute;
constexpr int kBins = 48;

}  // namespace

std::string_view to_string(StormClass c) {
  static constexpr std::array<std::string_view, 5> kNames{"weak", "moderate", "intense", "severe", "extreme"};
  return enum_name(kNames, c, "weak");
}

std::optional<StormClass> classify(double dh, const StormThresholds& t) {
  if (!(dh <= t.weak)) return std::nullopt;
  if (dh <= t.extreme) return StormClass::extreme;
  if (dh <= t.severe) return StormClass::severe;
  if (dh <= t.intense) return StormClass::intense;
  if (dh <= t.moderate) return StormClass::moderate;
  return StormClass::weak;
}

StormDetector::StormDetector(StormDetectorOptions options) : o_(std::move(options)) {}

void StormDetector::push(TimeNs t, double x, double y, double z) {
  if (!std::isfinite(x) || !std::isfinite(y)) {
    ++gaps_;
    return;
  }
  if (!raw_.empty() && t <= raw_.back().t) return;  // not in time order: ignored
  if (!raw_.empty() && t - raw_.back().t > kMedianGap) {
    ++gaps_;
    raw_.clear();
  }
  const double h = std::hypot(x, y);
  if (!warmed_ && std::isfinite(z) && h > 0) {
    sum_tan_i_ += z / h;
    ++n_tan_i_;
  }
  raw_.push_back({t, h});
  if (raw_.size() < 5) return;
  if (raw_.size() > 5) raw_.pop_front();
  std::array<double, 5> v{};
  for (std::size_t i = 0; i < 5; ++i)
    v[i] = raw_[i].h;
  std::nth_element(v.begin(), v.begin() + 2, v.end());
  process(raw_[2].t, v[2]);
}

double StormDetector::sq_at(TimeNs t) const {
  const double pos = seconds_from_ns(t - floor_div(t, kNsPerDay) * kNsPerDay) / (kSecPerDay / kBins) - 0.5;
  const int b0 = static_cast<int>(std::floor(pos));
  const double f = pos - b0;
  const auto bin = [](int b) { return static_cast<std::size_t>(((b % kBins) + kBins) % kBins); };
  const auto value = [&](std::size_t b) { return sq_known_[b] ? sq_[b] : held_sq_; };
  return (1 - f) * value(bin(b0)) + f * value(bin(b0 + 1));
}

void StormDetector::learn(TimeNs t, double h, double dt_s) {
  const double a_level = 1 - std::exp(-dt_s / (o_.level_tau_days * kSecPerDay));
  // The expectile's weight: residuals above the baseline count 2e, below it 2(1 − e).
  const auto weight = [&](double r) {
    return 2 * (r > 0 ? o_.baseline_expectile : 1 - o_.baseline_expectile);
  };
  const double r_level = h - sq_at(t) - level_;
  level_ += a_level * weight(r_level) * r_level;
  // Each bin is visited 1/48 of the day: its time constant in visited time is tau/48.
  const double a_sq = 1 - std::exp(-dt_s / (o_.sq_tau_days * kSecPerDay / kBins));
  const double pos = seconds_from_ns(t - floor_div(t, kNsPerDay) * kNsPerDay) / (kSecPerDay / kBins) - 0.5;
  const int b0 = static_cast<int>(std::floor(pos));
  const double f = pos - b0;
  const double target = h - level_;
  for (int k = 0; k < 2; ++k) {
    const auto b = static_cast<std::size_t>((((b0 + k) % kBins) + kBins) % kBins);
    const double w = k == 0 ? 1 - f : f;
    if (!sq_known_[b]) {
      if (w >= 0.5) {
        sq_[b] = target;
        sq_known_[b] = true;
      }
    } else {
      sq_[b] += a_sq * w * weight(target - sq_[b]) * (target - sq_[b]);
    }
  }
  held_sq_ = target;
  // Once a day, put the daily curve's mean into the level, so that the two do not wander apart.
  const std::int64_t day = floor_div(t, kNsPerDay);
  if (day != recentred_day_ && std::all_of(sq_known_.begin(), sq_known_.end(), [](bool k) { return k; })) {
    double m = 0;
    for (double s : sq_)
      m += s;
    m /= kBins;
    for (double& s : sq_)
      s -= m;
    level_ += m;
    held_sq_ -= m;
    recentred_day_ = day;
  }
}

void StormDetector::process(TimeNs t, double h) {
  if (!have_first_) {
    first_t_ = t;
    have_first_ = true;
  }
  if (!warmed_) {
    warm_h_.push_back(h);
    if (seconds_from_ns(t - first_t_) < o_.warmup_min * 60.0) return;
    std::nth_element(warm_h_.begin(), warm_h_.begin() + static_cast<std::ptrdiff_t>(warm_h_.size() / 2),
                     warm_h_.end());
    level_ = warm_h_[warm_h_.size() / 2];
    warm_h_.clear();
    warm_h_.shrink_to_fit();
    double lat = 0;
    if (o_.geomagnetic_latitude_deg)
      lat = *o_.geomagnetic_latitude_deg;
    else if (n_tan_i_ > 0)
      lat = std::atan(0.5 * sum_tan_i_ / static_cast<double>(n_tan_i_)) * 180 / std::numbers::pi;
    lat_deg_ = lat;
    const double clamped = std::clamp(std::abs(lat), 0.0, o_.max_abs_latitude_deg);
    scale_ = o_.latitude_scaling ? 1 / std::cos(clamped * std::numbers::pi / 180) : 1.0;
    recentred_day_ = floor_div(t, kNsPerDay);
    warmed_ = true;
    last_t_ = t;
    have_last_ = true;
    last_above_onset_ = t;
    return;
  }
  const double dt_s = have_last_ ? std::min(seconds_from_ns(t - last_t_), 600.0) : 60.0;
  last_t_ = t;
  const double dh = h - level_ - sq_at(t);
  last_dh_ = dh;
  const double dh_eq = dh * scale_;
  const bool quiet = std::abs(dh) < o_.quiet_nt;

  // Trailing hour of the Dst-equivalent ΔH.
  hour_.push_back({t, dh_eq});
  hour_sum_ += dh_eq;
  while (!hour_.empty() && hour_.front().t <= t - kHour) {
    hour_sum_ -= hour_.front().h;
    hour_.pop_front();
  }
  recent_h_.push_back({t, h - sq_at(t)});
  while (recent_h_.front().t <= t - kHour)
    recent_h_.pop_front();
  const bool hour_valid = hour_.size() >= 10 && t - hour_.front().t >= 45 * kNsPerMinute;
  const double hour_mean = hour_valid ? hour_sum_ / static_cast<double>(hour_.size()) : 0.0;

  // Sudden commencement: a rise of ≥ sc_min_nt within 5 minutes from a quiet sample, after
  // sc_quiet_before_h without a disturbed one. The samples of the rise itself are disturbed when it
  // is large: what counts is the time before its start.
  const bool calm = quiet && !open_;
  sc_window_.push_back({t, h, calm});
  while (sc_window_.front().t < t - kScWindow) {
    if (!sc_window_.front().quiet) disturbed_before_window_ = sc_window_.front().t;
    sc_window_.pop_front();
  }
  if (sc_candidate_ && t <= sc_growth_end_) {
    // The rise goes on for a few minutes after it is seen (a filtered step is spread out).
    sc_candidate_->amplitude_nt = std::max(sc_candidate_->amplitude_nt, h - sc_base_h_);
  } else if (!open_) {
    if (sc_candidate_ && seconds_from_ns(t - sc_candidate_->time) > o_.sc_max_lead_h * 3600)
      sc_candidate_.reset();
    // The lowest sample, the latest of equals: a flat stretch before the rise is not its start.
    auto lowest = sc_window_.begin();
    for (auto p = sc_window_.begin(); p != sc_window_.end(); ++p)
      if (p->h <= lowest->h) lowest = p;
    const double rise = h - lowest->h;
    TimeNs disturbed = disturbed_before_window_;
    for (auto p = sc_window_.begin(); p != lowest; ++p)
      if (!p->quiet) disturbed = p->t;
    // …from a quiet magnetosphere: after sc_quiet_before_h of quiet, else it is an electrojet.
    const bool quiet_before = seconds_from_ns(lowest->t - disturbed) >= o_.sc_quiet_before_h * 3600;
    // The largest rise of the last sc_max_lead_h wins: a storm has one commencement, noise many.
    if (lowest->quiet && quiet_before && rise >= o_.sc_min_nt &&
        (!sc_candidate_ || rise > sc_candidate_->amplitude_nt)) {
      // Its start: the first sample more than a tenth of the rise above the lowest one.
      auto start = lowest;
      while (start != std::prev(sc_window_.end()) && start->h - lowest->h <= 0.1 * rise)
        ++start;
      sc_candidate_ = SuddenCommencement{start->t, rise};
      sc_base_h_ = lowest->h;
      sc_growth_end_ = t + kScWindow;
    }
  }

  if (!open_) {
    if (hour_valid && hour_mean < o_.thresholds.weak) {
      StormEvent e;
      e.source = o_.source;
      e.onset = last_above_onset_;
      e.minimum_time = t - kHour / 2;
      e.delta_h_scaled_nt = hour_mean;
      e.delta_h_nt = hour_mean / scale_;  // the scale is fixed from the warm-up on
      e.delta_h_min_1min_nt = dh;
      e.delta_h_min_1min_time = t;
      if (sc_candidate_ && sc_candidate_->time <= e.onset &&
          seconds_from_ns(e.onset - sc_candidate_->time) <= o_.sc_max_lead_h * 3600) {
        e.sudden_commencement = sc_candidate_;
        e.onset = sc_candidate_->time;
        sc_candidate_.reset();
      }
      open_ = e;
      confirmed_ = false;
      opened_at_ = t;
    } else if (quiet) {
      learn(t, h, dt_s);
    }
    if (dh_eq >= o_.onset_nt) last_above_onset_ = t;
  }
  // A storm is hours long: the hourly mean must stay below the weak threshold for confirm_h, or
  // the event was a substorm bay (frequent poleward of ≈ 50°) and is dropped.
  if (open_ && !confirmed_) {
    if (hour_valid && hour_mean >= o_.thresholds.weak) {
      if (open_->sudden_commencement) sc_candidate_ = open_->sudden_commencement;
      open_.reset();
    } else if (seconds_from_ns(t - opened_at_) >= o_.confirm_h * 3600) {
      confirmed_ = true;
    }
  }
  if (open_) {
    if (hour_valid && hour_mean < open_->delta_h_scaled_nt) {
      open_->delta_h_scaled_nt = hour_mean;
      open_->delta_h_nt = hour_mean / scale_;
      open_->minimum_time = t - kHour / 2;
    }
    if (dh < open_->delta_h_min_1min_nt) {
      open_->delta_h_min_1min_nt = dh;
      open_->delta_h_min_1min_time = t;
    }
    open_->storm_class = classify(open_->delta_h_scaled_nt, o_.thresholds).value_or(StormClass::weak);
    // The end: the hourly mean back above half the weak threshold and staying there for
    // recovery_hold_h (a positive excursion of the electrojets inside a storm does not end it).
    if (hour_valid && hour_mean >= 0.5 * o_.thresholds.weak) {
      if (!recovered_since_) recovered_since_ = t;
    } else if (hour_valid) {
      recovered_since_.reset();
    }
    if (confirmed_ && recovered_since_ &&
        seconds_from_ns(t - *recovered_since_) >= o_.recovery_hold_h * 3600) {
      close_event(*recovered_since_, false);
    } else if (confirmed_ && seconds_from_ns(t - open_->onset) > o_.max_event_days * kSecPerDay) {
      // Too long for a storm: take the last hour as the new quiet level.
      std::vector<double> v;
      for (const Point& p : recent_h_)
        v.push_back(p.h);
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      level_ = v[v.size() / 2];
      hour_.clear();
      hour_sum_ = 0;
      close_event(t, true);
    }
  }
}

void StormDetector::close_event(TimeNs t, bool reset) {
  open_->storm_class = classify(open_->delta_h_scaled_nt, o_.thresholds).value_or(StormClass::weak);
  open_->end = t;
  open_->baseline_reset = reset;
  closed_.push_back(std::move(*open_));
  open_.reset();
  recovered_since_.reset();
  last_above_onset_ = t;
}

TimeNs StormDetector::earliest_onset() const {
  TimeNs t = last_above_onset_ - ns_from_seconds(o_.sc_max_lead_h * 3600);
  if (open_) t = std::min(t, open_->onset);
  for (const StormEvent& e : closed_)
    t = std::min(t, e.onset);
  return t;
}

std::optional<StormEvent> StormDetector::pop() {
  if (closed_.empty()) return std::nullopt;
  StormEvent e = std::move(closed_.front());
  closed_.pop_front();
  return e;
}

StormAgreement agree(const std::vector<StormEvent>& a, const std::vector<StormEvent>& b, TimeNs tolerance) {
  StormAgreement r;
  std::vector<bool> used_b(b.size(), false);
  const auto end_of = [](const StormEvent& e) { return e.end.value_or(INT64_MAX); };
  for (std::size_t i = 0; i < a.size(); ++i) {
    std::optional<std::size_t> best;
    for (std::size_t j = 0; j < b.size(); ++j) {
      if (used_b[j]) continue;
      const bool overlap = a[i].onset - tolerance <= end_of(b[j]) && b[j].onset - tolerance <= end_of(a[i]);
      if (!overlap) continue;
      if (!best || std::llabs(b[j].onset - a[i].onset) < std::llabs(b[*best].onset - a[i].onset)) best = j;
    }
    if (!best) {
      r.only_a.push_back(i);
      continue;
    }
    used_b[*best] = true;
    const StormEvent& eb = b[*best];
    r.matched.push_back({i, *best, seconds_from_ns(eb.onset - a[i].onset),
                         seconds_from_ns(eb.minimum_time - a[i].minimum_time),
                         a[i].delta_h_scaled_nt != 0 ? eb.delta_h_scaled_nt / a[i].delta_h_scaled_nt : 0.0,
                         eb.storm_class == a[i].storm_class});
  }
  for (std::size_t j = 0; j < b.size(); ++j)
    if (!used_b[j]) r.only_b.push_back(j);
  const std::size_t n = a.size() + b.size();
  r.score = n == 0 ? 1.0 : 2.0 * static_cast<double>(r.matched.size()) / static_cast<double>(n);
  return r;
}

}  // namespace moura
