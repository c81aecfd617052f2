<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile for camera frames larger than 512 kB (e.g. 640x480 bgr8 = 921 kB).
  Fast DDS's default shared-memory segment is 512 kB; a larger message falls back to fragmented UDP,
  which here cost ~14 ms per reliable message and lost ~30 % of a best-effort 30 fps stream
  (docs/benchmarks.md, "Transport"; README, "Run on your camera"). This profile keeps shared memory
  (8 MB segment, messages up to 4 MB) plus UDPv4 for other hosts. Use it for the process that PUBLISHES
  the large frames:

    FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/fastdds_large_frames.xml <your camera driver>
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>carefulness_shm_8mb</transport_id>
      <type>SHM</type>
      <segment_size>8388608</segment_size>
      <maxMessageSize>4194304</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>carefulness_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="carefulness_large_frames" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>carefulness_shm_8mb</transport_id>
        <transport_id>carefulness_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
