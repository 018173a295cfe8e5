<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of SMART (exported by scripts/env.sh as FASTRTPS_DEFAULT_PROFILES_FILE).
  Shared memory with a segment large enough for several 1280x720 bgr8 images (2.76 MB
  each), plus UDPv4 so that discovery, services and peers on other hosts keep working.
  Measured in docs/transport.md (bench/camera_latency.py).

  /smart/world (reliable, depth 1, 30 a second to every reader): no heartbeat piggybacked
  on each sample, so the readers do not answer every world with an ACKNACK (vision's
  process spent ~0.2 ms of CPU a frame receiving them: docs/transport.md). The periodic
  heartbeat still runs; a lost world is superseded by the next one 33 ms later anyway.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>smart_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <maxMessageSize>8388608</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>smart_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="smart_participant" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>smart_shm</transport_id>
        <transport_id>smart_udp</transport_id>
      </userTransports>
    </rtps>
  </participant>
  <data_writer profile_name="/smart/world">
    <qos>
      <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
    </qos>
  </data_writer>
</profiles>
