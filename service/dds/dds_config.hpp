// The settings of a moura DDS participant: the station's `[dds]` section as loaded (service/config.cpp)
// and what `moura monitor` and the tests build by hand. Plain values, without Cyclone's headers, so
// that the station's configuration can hold them (service/station_config.hpp).
#pragma once

#include <string>
#include <string_view>

namespace moura::dds {

// The project's default: loopback only, unicast, auto participant index (a station opts into its
// real interface in its own config). The same as deploy/dds/loopback.xml. Cyclone takes indices
// below the maximum, 0 … 118: 119 participants (processes) a host and domain, whose unicast ports
// (7410 + 250·domain + 2·index and the next) stay inside the domain's own 250 ports (docs/dds.md,
// "Many participants on one host"). Each socket asks for an 8 MiB receive buffer and takes what the
// kernel grants (net.core.rmem_max): a monitor of many stations lost datagrams at Cyclone's 1 MiB.
inline constexpr int kLoopbackMaxAutoParticipantIndex = 119;
inline constexpr const char* kLoopbackConfig =
    "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>119</MaxAutoParticipantIndex><Peers><Peer Address=\"127.0.0.1\"/></Peers>"
    "</Discovery><Internal><SocketReceiveBufferSize min=\"default\" max=\"8MiB\"/></Internal></Domain>"
    "</CycloneDDS>";
static_assert(std::string_view(kLoopbackConfig).find("<MaxAutoParticipantIndex>119<") !=
                  std::string_view::npos,
              "kLoopbackConfig carries kLoopbackMaxAutoParticipantIndex");

// DDS Security (docs/security.md): files, given to Cyclone's authentication, access-control and
// cryptography plugins as `dds.sec.*` properties of the participant's QoS. Per participant rather
// than the domain's XML, so that one process can hold participants of different identities (and
// a station's own XML stays free of it); when enabled it replaces any <Security> in `config`.
// The loader makes the paths absolute (a relative one is taken from the config file's folder).
struct Security {
  bool enabled = false;
  std::string identity_ca, identity_certificate, private_key;  // PEM files
  std::string permissions_ca;                                  // PEM file
  std::string governance, permissions;                         // S/MIME-signed XML files

  bool operator==(const Security&) const = default;
};

struct DdsConfig {
  int domain_id = 0;
  // Cyclone XML, inline (`<CycloneDDS>...`) or a `file://` URI; several joined with commas merge.
  // An empty `[dds] config` is loaded as kLoopbackConfig (and printed back as empty).
  std::string config = kLoopbackConfig;
  std::string partition;  // empty: the default partition; one per network of stations
  // Seconds of CalibratedSample (of data time, at the frame rate) the station's writer keeps for a
  // subscriber that has not acknowledged them: a stalled client or link that comes back within it
  // loses nothing (sample_history() in dds.hpp).
  double sample_history_s = 30;
  Security security;

  bool operator==(const DdsConfig&) const = default;
};

}  // namespace moura::dds
