// The one mapping from the service's values to the DDS topics' samples (the idlc-generated structs of
// service/dds/moura.idl), the twin of service/rows.hpp, and the station's writers of them.
//
// A sample's string fields point into the strings it is made from, until it is written: those must be
// lvalues that outlive the write. A temporary's buffer is gone by then (a temporary's text, read by
// dds_write, was an AddressSanitizer finding), so the overloads taking one are deleted.
//
// Where the store has a row of the value (minutes, comparisons, estimates, storms), the sample is made
// from that row (service/rows.hpp), so DDS and the store hold the same numbers and texts.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "core/time.hpp"
#include "fusion/comparison.hpp"
#include "intermagnet/reference_client.hpp"
#include "service/dds/dds.hpp"
#include "service/store_rows.hpp"

namespace moura::dds {

// A string a sample's field points into: an lvalue only.
class Text {
 public:
  Text(const std::string& s) : s_(s) {}  // implicit: any lvalue string
  Text(std::string&&) = delete;
  char* get() const { return const_cast<char*>(s_.c_str()); }

 private:
  const std::string& s_;
};

// `received`: host UTC when the frame's line was taken from the input.
moura_CalibratedSample calibrated_sample(Text station, const CalibratedSample& s, TimeNs received);
moura_MinuteSample minute_sample(const MinuteRow& r);
moura_MinuteSample minute_sample(MinuteRow&&) = delete;
moura_ReferenceMinute reference_minute(Text observatory, const intermagnet::ReferenceMinute& m,
                                       Text data_type);
// `clock_offset_s`: the [comparison] clock offset the comparison was made with.
moura_Comparison comparison_sample(const ComparisonRow& r, double clock_offset_s);
moura_Comparison comparison_sample(ComparisonRow&&, double) = delete;
moura_OffsetDriftEstimate estimate_sample(const EstimateRow& r);
moura_OffsetDriftEstimate estimate_sample(EstimateRow&&) = delete;
moura_RotationEstimate rotation_sample(const RotationRow& r);
moura_RotationEstimate rotation_sample(RotationRow&&) = delete;
moura_StormEvent storm_sample(const StormRow& r);
moura_StormEvent storm_sample(StormRow&&) = delete;
moura_KIndexSample kindex_sample(const KIndexRow& r);
moura_KIndexSample kindex_sample(KIndexRow&&) = delete;

// What a Health sample says, besides the frame check's suppression.
struct HealthStatus {
  TimeNs time = 0;  // the service's clock
  double uptime_s = 0, frame_rate_hz = 0;
  TimeNs last_reference = 0;  // 0: none yet
  std::size_t alignment_backlog = 0;
  std::string store_state, detail;
};
// Suppressed fraction per axis: the frames with a transmission error on it, of all frames.
moura_Health health_sample(Text station, const HealthStatus& h, const FrameCheckStats& frame_check);
moura_Health health_sample(Text, HealthStatus&&, const FrameCheckStats&) = delete;
moura_ReportAnnouncement report_announcement(Text station, Text date, Text path);

// The station's participant and its writer of each topic. A write is true when DDS took the sample.
class Publisher {
 public:
  // nullptr, with `error`, when the participant or a writer cannot be created. The CalibratedSample
  // writer is `sample_history` deep (dds::sample_history).
  static std::unique_ptr<Publisher> create(const DdsConfig& config, int sample_history, std::string& error);
  // No participant and no writer: every write() is false (`moura reprocess`, which publishes nothing).
  static std::unique_ptr<Publisher> none();

  bool write(const moura_CalibratedSample& s) { return put(sample_, &s); }
  bool write(const moura_MinuteSample& s) { return put(minute_, &s); }
  bool write(const moura_ReferenceMinute& s) { return put(reference_, &s); }
  bool write(const moura_Comparison& s) { return put(comparison_, &s); }
  bool write(const moura_OffsetDriftEstimate& s) { return put(estimate_, &s); }
  bool write(const moura_StormEvent& s) { return put(storm_, &s); }
  bool write(const moura_RotationEstimate& s) { return rotation_ && put(rotation_, &s); }
  bool write(const moura_KIndexSample& s) { return kindex_ && put(kindex_, &s); }
  // Why there is no KIndexSample writer ("" when there is one), as for RotationEstimate.
  const std::string& kindex_error() const { return kindex_error_; }
  // Why there is no RotationEstimate writer ("" when there is one): a station whose DDS Security
  // permissions predate the topic goes on without it rather than not start.
  const std::string& rotation_error() const { return rotation_error_; }
  bool write(const moura_Health& s) { return put(health_, &s); }
  bool write(const moura_ReportAnnouncement& s) { return put(report_, &s); }

 private:
  Publisher() = default;
  static bool put(const std::unique_ptr<Writer>& w, const void* sample);
  std::unique_ptr<Participant> participant_;
  std::unique_ptr<Writer> sample_, minute_, reference_, comparison_, estimate_, storm_, health_, report_;
  std::unique_ptr<Writer> rotation_;  // none when the permissions do not grant it
  std::string rotation_error_;
  std::unique_ptr<Writer> kindex_;  // the same (issue 14)
  std::string kindex_error_;
};

}  // namespace moura::dds
