<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of NCTF_DISCOVERY=loopback (scripts/env.sh,
  docs/security.md): every participant talks UDP on 127.0.0.1 only (sockets bound to
  127.0.0.1, discovery by unicast to the well-known ports of 127.0.0.1, no multicast) and
  has no shared-memory transport, so no other host can reach it.

  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the default mode) cannot give that: with it
  rmw_fastrtps installs its own transports (shared memory plus UDP bound to every
  interface) over any profile. rmw_fastrtps uses this profile's transports only with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; env.sh sets both.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <!-- participants per domain that discovery reaches (rmw_fastrtps' LOCALHOST value) -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="nctf_loopback_udp" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>loopback_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <!-- Announce the participant every 100 ms for its first 2 s (Fast DDS: 5 times),
             then every 0.5 s (Fast DDS: 3 s). Processes started together (a graph coming
             up) otherwise missed one another's first announcements. And a participant
             that joins a running graph loses the peers' replies to its first
             announcement whenever they arrive before it listens (Fast DDS announces
             before it registers its receivers); it then learns of each peer from that
             peer's next periodic announcement, so this period bounds its wait
             (docs/faults.md, "Discovery"). -->
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
        <!-- a unicast locator keeps the default multicast one from being made -->
        <metatrafficUnicastLocatorList><locator/></metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
