<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile for JOSHUA's ROS 2 processes (joshua/ros/transport.py sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is already set).

  The only change from Fast DDS's built-in transports is an 8 MiB shared-memory segment per
  participant instead of 512 KiB. Two 224x224 rgb8 frames per control cycle at 200 Hz are 60 MB/s;
  when a subscriber is descheduled for ~100 ms the default segment fills and Fast DDS drops samples
  of every topic, the small JointState trigger included. UDPv4 stays as built in (all interfaces),
  so discovery and other hosts work as before.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>joshua_shm</transport_id>
      <type>SHM</type>
      <segment_size>8388608</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>joshua_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="joshua_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>joshua_shm</transport_id>
        <transport_id>joshua_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
