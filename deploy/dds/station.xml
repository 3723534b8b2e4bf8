<?xml version="1.0" encoding="UTF-8"?>
<!-- A field station's Cyclone DDS configuration (installed as /etc/moura/dds.xml; read through
     station.toml's [dds] config = "file:///etc/moura/dds.xml"). Edit the lines marked EDIT.
     The project's default, when [dds] config is empty, is loopback only (loopback.xml).
     See docs/operations.md, "DDS network", for the choices and the firewall ports. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <!-- Id="any": the domain id is [dds] domain_id in station.toml (0 … 232), and every monitor and
       station that should hear each other uses the same one. A partition ([dds] partition)
       separates networks of stations that share a domain. -->
  <Domain Id="any">
    <General>
      <Interfaces>
        <!-- As shipped: loopback only. Nothing leaves the host until the station opts in:
             `moura config check` and `moura serve` warn while DDS reaches beyond loopback without
             [dds.security] in station.toml (docs/security.md).
             EDIT to publish on the station's network: replace "lo" by the station's interface, by
             name (`ip -br addr`), e.g. name="eth0", and turn on DDS Security
             ([dds.security] in station.toml; the PKI of docs/security.md). Cyclone refuses to
             start when the interface does not exist or has no IPv4 address, so a wrong name is an
             error in the journal, not a silent fall-back to another interface. -->
        <NetworkInterface name="lo"/>
      </Interfaces>
      <!-- Multicast. false: unicast only, peers are listed below (routed links, VPNs, cellular
           modems, most firewalls). spdp: discovery by multicast, data by unicast (a LAN where
           multicast works, e.g. Wi-Fi). true: multicast for discovery and data (a wired LAN).
           With true or spdp, the peers below may be removed. -->
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <!-- With multicast off, the participant index must be auto (or discovery finds nothing):
           each process on this host takes the next free index, 0 … MaxAutoParticipantIndex, and
           its unicast ports from it (UDP 7410 + 250·domain + 2·index and the port after it). -->
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>
      <Peers>
        <!-- Local monitors (`moura monitor` on this host). -->
        <Peer Address="127.0.0.1"/>
        <!-- EDIT with the interface above: the hosts that subscribe to this station (a monitoring
             server, another station), one Peer each, by address or name. 192.0.2.10 is a
             documentation address: replace it.
        <Peer Address="192.0.2.10"/>
        -->
      </Peers>
    </Discovery>
    <Internal>
      <!-- Each socket asks for an 8 MiB receive buffer and accepts whatever the kernel grants, so a
           small net.core.rmem_max is never an error; raise it (sysctl net.core.rmem_max=8388608) on
           a host that receives many stations (docs/dds.md, "Many participants on one host"). -->
      <SocketReceiveBufferSize min="default" max="8MiB"/>
    </Internal>
    <!-- To debug discovery, uncomment: Cyclone's trace goes to the journal with the service's log.
    <Tracing>
      <Verbosity>fine</Verbosity>
      <OutputFile>stderr</OutputFile>
    </Tracing>
    -->
  </Domain>
</CycloneDDS>
