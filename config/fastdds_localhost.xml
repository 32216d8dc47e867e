<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of mocap_ros nodes when ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (what
  mocap_graph sets by default): shared memory with a segment large enough for a burst of
  stereo images (the default 512 KiB segment drops best-effort images of 230-300 KB each; 12 MiB
  holds two 640x480 frames of every image topic, and each process pays its size in memory), and
  UDP on the loopback interface only.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>mocap_shm</transport_id>
      <type>SHM</type>
      <segment_size>12582912</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>mocap_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="mocap_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <!-- Announce every 100 ms for the first 3 s (Fast DDS: 5 times, then every 3 s):
               the graph's processes start together and busy both cores, and a participant
               whose first 5 announcements went unseen was found only 3 s later. -->
          <initialAnnouncements>
            <count>30</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
      <userTransports>
        <transport_id>mocap_shm</transport_id>
        <transport_id>mocap_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
