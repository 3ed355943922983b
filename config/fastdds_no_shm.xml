<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for every process that ric starts: UDPv4 transport only.
     Fast DDS's default shared-memory transport leaves segments in /dev/shm when a process
     is killed (a crash, SIGKILL); with UDP on the loopback nothing is left behind. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ric_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ric_udp_only" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ric_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
