<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the package's local runs (unicycle-run, the launch
  files, the test suite), used only when the user has no profile of their own
  (FASTRTPS_DEFAULT_PROFILES_FILE, FASTDDS_DEFAULT_PROFILES_FILE,
  DEFAULT_FASTRTPS_PROFILES.xml in the working directory) and the RMW is Fast
  DDS. unicycle_control/nodes/middleware.py says why each setting is here.

  participant: Fast DDS announces a new participant 5 times, 0.1 s apart,
  then every 3 s. The graph's processes come up over a second or more, so a
  participant whose first announcements went out before the others existed
  was found only at its next periodic one. Announcing every 0.1 s for the
  first 5 s covers the start-up.

  data_writer: a reliable writer sends a heartbeat every 3 s by default, and
  its readers acknowledge what they received only in answer to one; so
  Publisher.wait_for_all_acked, which every node calls before it destroys its
  writers (a lagging recorder must not lose the last samples), waited up to
  3 s for samples that had long arrived. A 50 ms heartbeat bounds that wait by
  50 ms. Nothing else of the writers' QoS is set here: the ROS QoS of each
  endpoint applies on top as usual.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="unicycle_control_local" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>50</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="unicycle_control_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
