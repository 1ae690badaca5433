<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS pinned to the loopback interface: no multicast, unicast discovery to 127.0.0.1 only
     (the participant indices 0..MaxAutoParticipantIndex of the domain). Used by cyclone_peer.py and
     tests/transport_ros2.rs via CYCLONEDDS_URI. Nothing leaves the host. -->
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
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
