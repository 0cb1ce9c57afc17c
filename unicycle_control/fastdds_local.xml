<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the package's local runs (unicycle-run, the launch
  files, the test suite: tools/run_graph.py, middleware_environment), used
  when the user has no profile of their own (FASTRTPS_DEFAULT_PROFILES_FILE,
  FASTDDS_DEFAULT_PROFILES_FILE, DEFAULT_FASTRTPS_PROFILES.xml in the working
  directory), chose no transports and no discovery range, and the RMW is Fast
  DDS. The processes then run with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT,
  so that this profile alone decides. fastdds_announcements.xml is the same
  without the transports and discovery, for when the user chose those.

  transports: UDPv4 only, no shared memory. Fast DDS's shared-memory
  transport keeps its segments as files in /dev/shm (fastrtps_*); a
  participant that is killed (SIGKILL, a crash, a test's timeout) leaves them
  there for good. rmw_fastrtps adds that transport itself whenever the
  discovery range is LOCALHOST, whatever the profile says; hence
  SYSTEM_DEFAULT. Loopback UDP costs some time per message
  (bench/bench_latency.py, bench/bench_graph.py; README, "Speed").

  discovery: what rmw_fastrtps sets for the LOCALHOST range, spelled out: no
  multicast (a unicast metatraffic locator of its own, its port chosen by Fast
  DDS), 127.0.0.1 as the initial peer, up to 32 participants per domain on
  this host (maxInitialPeersRange).

  announcements: Fast DDS announces a new participant 5 times, 0.1 s apart,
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
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>unicycle_control_udpv4</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="unicycle_control_local" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>unicycle_control_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>50</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
        <metatrafficUnicastLocatorList>
          <locator><udpv4/></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="unicycle_control_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
