<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of SMART (exported by scripts/env.sh as FASTRTPS_DEFAULT_PROFILES_FILE).
  Shared memory with a segment large enough for several 1280x720 bgr8 images (2.76 MB
  each), plus UDPv4 so that discovery, services and peers on other hosts keep working.
  Measured in docs/transport.md (bench/camera_latency.py).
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
</profiles>
