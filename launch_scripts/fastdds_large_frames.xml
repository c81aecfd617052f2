<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile for camera frames larger than 512 kB (e.g. 640x480 bgr8 = 921 kB) and for
  nodes on two hosts (docs/two_hosts.md).
  Fast DDS's default shared-memory segment is 512 kB; a larger message falls back to fragmented UDP,
  which here cost ~14 ms per reliable message and lost ~30 % of a best-effort 30 fps stream
  (docs/benchmarks.md, "Transport"; README, "Run on your camera"). This profile keeps shared memory
  (8 MB segment, messages up to 4 MB) plus UDPv4 for other hosts. Use it for the process that PUBLISHES
  the large frames:

    FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/fastdds_large_frames.xml <your camera driver>

  Between hosts every message goes over UDPv4, a 307 kB FlowField as five datagrams: with the system's
  default 208 kB socket buffers the receiving host dropped ~10 datagrams a second and the reliable link
  resent them (15-30 % more bytes). The 4 MB buffers below dropped none. Linux caps them at
  net.core.rmem_max / wmem_max: raise those to 4194304 on both hosts, and give the profile to every
  process on both hosts (it is the receiving side that drops). maxInitialPeersRange: with
  ROS_STATIC_PEERS and no multicast, a process is found through a peer address only among the first
  N processes there (Fast DDS's default 4); with four other processes on each host the graph did not
  connect, with 32 it did. docs/two_hosts.md has the recipe and the figures.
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
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxInitialPeersRange>32</maxInitialPeersRange>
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
