<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the package's local runs when the user chose the
  transports or the discovery range (ROS_AUTOMATIC_DISCOVERY_RANGE,
  ROS_LOCALHOST_ONLY, FASTDDS_BUILTIN_TRANSPORTS) but has no profile of their
  own, and the RMW is Fast DDS (tools/run_graph.py, middleware_environment):
  fastdds_local.xml without its transports and discovery, which are then what
  the user's settings make of them.

  participant: Fast DDS announces a new participant 5 times, 0.1 s apart,
  then every 3 s. The graph's processes come up over a second or more, so a
  participant whose first announcements go out before the others exist is
  found only at its next periodic one. Announcing every 0.1 s for the
  first 5 s covers the start-up.

  data_writer: a reliable writer sends a heartbeat every 3 s by default, and
  its readers acknowledge what they received only in answer to one; so
  Publisher.wait_for_all_acked, which every node calls before it destroys its
  writers (a lagging recorder must not lose the last samples), would wait up
  to 3 s for samples that have long arrived. A 50 ms heartbeat bounds that wait by
  50 ms. Nothing else of the writers' QoS is set here: the ROS QoS of each
  endpoint applies on top as usual.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="unicycle_control_announcements" is_default_profile="true">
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
