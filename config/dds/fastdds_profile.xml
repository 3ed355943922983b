<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for every process ric starts (FASTRTPS_DEFAULT_PROFILES_FILE, set by
  ric_bringup.running.rosenv). A reliable writer repairs a sample its reader missed (a reader
  that stalled while its shared-memory queue was full, say) only after the reader asks,
  and the reader asks when a heartbeat comes: every 3 s by default, longer than the
  lockstep deadline. Every 50 ms instead.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="ric_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
