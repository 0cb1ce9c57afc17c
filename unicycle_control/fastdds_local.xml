<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of unicycle-run's processes (issue 14), used
  only when the user has no profile of their own (FASTRTPS_DEFAULT_PROFILES_FILE,
  FASTDDS_DEFAULT_PROFILES_FILE, DEFAULT_FASTRTPS_PROFILES.xml in the working
  directory) and the RMW is Fast DDS.

  Fast DDS announces a new participant 5 times, 0.1 s apart, then every 3 s.
  The graph's processes come up over a second or more (each imports rclpy
  and its node), so a participant whose first announcements went out before
  the others existed was found only at its next periodic one: 2-3 s of every
  start-up. Announcing every 0.1 s for the first 5 s covers the start-up; the
  rmw's settings (discovery range, domain) apply on top as usual.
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
</profiles>
