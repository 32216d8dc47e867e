<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of mocap_ros nodes on a robot's network (ROS_AUTOMATIC_DISCOVERY_RANGE
  SUBNET or unset): the same large shared-memory segment for nodes on one host, and UDP on
  every interface for nodes on other hosts.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>mocap_shm</transport_id>
      <type>SHM</type>
      <segment_size>12582912</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>mocap_udp</transport_id>
      <type>UDPv4</type>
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
        <transport_id>mocap_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
