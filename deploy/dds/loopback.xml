<?xml version="1.0" encoding="UTF-8"?>
<!-- moura's default (embedded in the program as dds::kLoopbackConfig): loopback only, unicast,
     automatic participant index (with multicast off it must be auto, or discovery finds nothing). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>119</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
    <Internal>
      <!-- Ask for 8 MiB per socket, accept what the kernel grants (capped by net.core.rmem_max;
           docs/dds.md, "Many participants on one host"). -->
      <SocketReceiveBufferSize min="default" max="8MiB"/>
    </Internal>
  </Domain>
</CycloneDDS>
