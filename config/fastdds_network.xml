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
      <userTransports>
        <transport_id>mocap_shm</transport_id>
        <transport_id>mocap_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
