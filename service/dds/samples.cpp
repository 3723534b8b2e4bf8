#include "service/dds/samples.hpp"

namespace moura::dds {

moura_CalibratedSample calibrated_sample(Text station, const CalibratedSample& s, TimeNs received) {
  moura_CalibratedSample d{};
  d.station = station.get();
  d.time_ns = s.time;
  d.seq = s.seq;
  for (std::size_t k = 0; k < 3; ++k) {
    d.b1[k] = s.b[0][k];
    d.b2[k] = s.b[1][k];
    d.gradient[k] = s.gradient[k];
  }
  d.h1 = s.h1;
  d.f1 = s.f1;
  d.h2 = s.h2;
  d.f2 = s.f2;
  d.tmp1 = s.tmp1;
  d.tmp2 = s.tmp2;
  d.alpha_deg = s.alpha_deg;
  d.beta_deg = s.beta_deg;
  d.g = s.g;
  d.flags = s.flags;
  d.received_ns = received;
  return d;
}

moura_MinuteSample minute_sample(const MinuteRow& r) {
  moura_MinuteSample d{};
  d.station = Text(r.station).get();
  d.time_ns = r.time;
  for (std::size_t k = 0; k < 3; ++k) {
    d.b1[k] = r.b1[k];
    d.b2[k] = r.b2[k];
  }
  d.tmp1 = r.tmp1;
  d.tmp2 = r.tmp2;
  d.coverage = static_cast<float>(r.coverage);
  return d;
}

moura_ReferenceMinute reference_minute(Text observatory, const intermagnet::ReferenceMinute& m,
                                       Text data_type) {
  moura_ReferenceMinute d{};
  d.observatory = observatory.get();
  d.time_ns = m.time;
  d.x = m.x;
  d.y = m.y;
  d.z = m.z;
  d.f = m.f;
  d.data_type = data_type.get();
  return d;
}

moura_Comparison comparison_sample(const ComparisonRow& r, double clock_offset_s) {
  moura_Comparison d{};
  d.station = Text(r.station).get();
  d.time_ns = r.time;
  for (std::size_t k = 0; k < 3; ++k) {
    d.reference[k] = r.reference[k];
    d.sensor1[k] = r.sensor1[k];
    d.sensor2[k] = r.sensor2[k];
  }
  for (std::size_t k = 0; k < 6; ++k)
    d.residual[k] = r.residual[k];
  d.clock_offset_s = clock_offset_s;
  return d;
}

moura_OffsetDriftEstimate estimate_sample(const EstimateRow& r) {
  moura_OffsetDriftEstimate d{};
  d.station = Text(r.station).get();
  d.axis = Text(r.axis).get();
  d.time_ns = r.time;
  d.eq22_ppm_per_c = r.eq22_ppm_per_c;
  d.per_c = r.per_c;
  d.stderr_per_c = r.stderr_per_c;
  d.bias_nt = r.bias_nt;
  d.temperature_span_c = r.temperature_span_c;
  d.n = static_cast<std::uint32_t>(r.n);
  d.status = Text(r.status).get();
  d.source = Text(r.source).get();
  d.new_per_c = r.new_per_c;
  d.sigma_per_c = r.sigma_per_c;
  d.sigma_statistical_per_c = r.sigma_statistical_per_c;
  d.sigma_systematic_per_c = r.sigma_systematic_per_c;
  d.eq22_per_c = r.eq22_per_c;
  d.eq22_sigma_per_c = r.eq22_sigma_per_c;
  d.gain_drift_per_c = r.gain_drift_per_c;
  d.gain_drift_sigma_per_c = r.gain_drift_sigma_per_c;
  d.offset_gain_correlation = r.offset_gain_correlation;
  d.gain_separable = r.gain_separable;
  d.verdict = Text(r.verdict).get();
  return d;
}

moura_RotationEstimate rotation_sample(const RotationRow& r) {
  moura_RotationEstimate d{};
  d.station = Text(r.station).get();
  d.sensor = Text(r.sensor).get();
  d.time_ns = r.time;
  d.valid = r.valid;
  d.reason = Text(r.reason).get();
  for (std::size_t i = 0; i < 9; ++i) {
    d.matrix[i] = r.matrix[i];
    d.configured[i] = r.configured[i];
    d.scale_skew[i] = r.scale_skew[i];
    d.scale_skew_sigma[i] = r.scale_skew_sigma[i];
  }
  for (std::size_t k = 0; k < 3; ++k) {
    d.angle_deg[k] = r.angle_deg[k];
    d.angle_sigma_deg[k] = r.angle_sigma_deg[k];
    d.angle_sigma_statistical_deg[k] = r.angle_sigma_statistical_deg[k];
    d.angle_sigma_systematic_deg[k] = r.angle_sigma_systematic_deg[k];
  }
  d.sigma_total_deg = r.sigma_total_deg;
  d.tau_s = r.tau_s;
  d.tau_sigma_s = r.tau_sigma_s;
  d.clock_offset_s = r.clock_offset_s;
  d.clock_offset_sigma_s = r.clock_offset_sigma_s;
  d.adopted = r.adopted;
  d.applied = r.applied;
  d.applied_since_ns = r.applied_since;
  d.n = static_cast<std::uint32_t>(r.n);
  d.days = static_cast<std::uint32_t>(r.days);
  return d;
}

moura_StormEvent storm_sample(const StormRow& r) {
  moura_StormEvent d{};
  d.station = Text(r.station).get();
  d.source = Text(r.source).get();
  d.onset_ns = r.onset;
  d.minimum_time_ns = r.minimum_time;
  d.delta_h_nt = r.delta_h_nt;
  d.storm_class = Text(r.storm_class).get();
  d.end_ns = r.end;
  d.sudden_commencement_ns = r.sudden_commencement;
  d.sudden_commencement_nt = r.sudden_commencement_nt;
  d.delta_h_scaled_nt = r.delta_h_scaled_nt;
  return d;
}

moura_KIndexSample kindex_sample(const KIndexRow& r) {
  moura_KIndexSample d{};
  d.station = Text(r.station).get();
  d.source = Text(r.source).get();
  d.provisional = r.provisional;
  d.start_ns = r.start;
  d.k = r.k;
  d.range_nt = r.range_nt;
  d.range_x_nt = r.range_x_nt;
  d.range_y_nt = r.range_y_nt;
  d.minutes = r.minutes;
  d.k9_nt = r.k9_nt;
  d.ak = r.ak;
  d.g = r.g;
  return d;
}

moura_Health health_sample(Text station, const HealthStatus& h, const FrameCheckStats& fc) {
  moura_Health d{};
  d.station = station.get();
  d.time_ns = h.time;
  d.uptime_s = h.uptime_s;
  d.frame_rate_hz = h.frame_rate_hz;
  for (int i = 0; i < kAxisCount; ++i)
    d.suppressed_fraction[i] =
        fc.frames > 0 ? static_cast<double>(fc.transmission_errors(i)) / static_cast<double>(fc.frames) : 0;
  for (std::size_t c = 0; c < static_cast<std::size_t>(kChannelCount); ++c)
    d.screened_fraction[c] =
        fc.frames > 0 ? static_cast<double>(fc.channel_spikes[c]) / static_cast<double>(fc.frames) : 0;
  d.last_reference_minute_ns = h.last_reference;
  d.reference_delay_s = h.last_reference > 0 ? static_cast<double>(h.time - h.last_reference) * 1e-9 : -1;
  d.alignment_backlog = static_cast<std::uint32_t>(h.alignment_backlog);
  d.store_state = Text(h.store_state).get();
  d.detail = Text(h.detail).get();
  return d;
}

moura_ReportAnnouncement report_announcement(Text station, Text date, Text path) {
  moura_ReportAnnouncement d{};
  d.station = station.get();
  d.date = date.get();
  d.path = path.get();
  return d;
}

std::unique_ptr<Publisher> Publisher::create(const DdsConfig& config, int sample_history,
                                             std::string& error) {
  std::unique_ptr<Publisher> p(new Publisher);
  p->participant_ = Participant::create(config, error);
  if (!p->participant_) return nullptr;
  const auto make = [&](const char* name, std::unique_ptr<Writer>& w, int history = 0) {
    w = std::make_unique<Writer>(*p->participant_, *find_topic(name), error, history);
    return w->ok();
  };
  if (!make("CalibratedSample", p->sample_, sample_history) || !make("MinuteSample", p->minute_) ||
      !make("ReferenceMinute", p->reference_) || !make("Comparison", p->comparison_) ||
      !make("OffsetDriftEstimate", p->estimate_) || !make("StormEvent", p->storm_) ||
      !make("Health", p->health_) || !make("ReportAnnouncement", p->report_))
    return nullptr;
  // New in issue 16: a station whose DDS Security permissions predate it may not be granted this topic;
  // it goes on without it (and says so) rather than not start.
  p->rotation_ =
      std::make_unique<Writer>(*p->participant_, *find_topic("RotationEstimate"), p->rotation_error_);
  if (!p->rotation_->ok()) {
    if (p->rotation_error_.empty()) p->rotation_error_ = "the writer was not created";
    p->rotation_.reset();
  }
  // New in issue 14, alike.
  p->kindex_ = std::make_unique<Writer>(*p->participant_, *find_topic("KIndexSample"), p->kindex_error_);
  if (!p->kindex_->ok()) {
    if (p->kindex_error_.empty()) p->kindex_error_ = "the writer was not created";
    p->kindex_.reset();
  }
  return p;
}

std::unique_ptr<Publisher> Publisher::none() {
  std::unique_ptr<Publisher> p(new Publisher);
  p->rotation_error_ = p->kindex_error_ = "no DDS";
  return p;
}

bool Publisher::put(const std::unique_ptr<Writer>& w, const void* sample) {
  return w && w->write(sample) == DDS_RETCODE_OK;
}

}  // namespace moura::dds
