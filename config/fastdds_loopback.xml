<?xml version="1.0" encoding="UTF-8"?>
<!--
  rimless_ros: loopback-only Fast DDS participant profile (docs/network.md).

  Applied to every participant of a process started with
    FASTDDS_DEFAULT_PROFILES_FILE=<this file>          (Fast DDS 3.x, ROS 2 Kilted)
    FASTRTPS_DEFAULT_PROFILES_FILE=<this file>         (Fast DDS 2.x, ROS 2 Jazzy)
    ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
  (rimless_ros.ros.dds_profile.ros_env sets all three).  SYSTEM_DEFAULT matters:
  with LOCALHOST (or SUBNET plus static peers) rmw_fastrtps replaces the transports
  of this profile by its own (UDP on 0.0.0.0, every interface).

  What it restricts, and how:
  * no built-in transports: only the two user transports below exist;
  * shared memory (same host only: a segment in /dev/shm);
  * UDPv4 on the loopback interface only: the interface allowlist limits the
    sockets (receive and send) to 127.0.0.1, and every locator (discovery and
    user data, unicast) is 127.0.0.1.  There is no multicast locator, hence no
    multicast receive socket on 0.0.0.0: participants find each other through
    the initial peers 127.0.0.1 (participant ids 0..maxInitialPeersRange-1 of
    the domain's port range).
  Verify with `ss -uanp`: every UDP socket of a ROS process is on 127.0.0.1.

  Discovery timing (bench/bench_discovery.py): more, faster initial
  announcements than Fast DDS's default (5 every 100 ms), so that two
  processes started together match without waiting for the periodic
  announcement (leaseAnnouncement).
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>rimless_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>rimless_udp_loopback</transport_id>
        <type>UDPv4</type>
        <!-- Participants per host reachable through the initial peers (rmw_fastrtps
             uses 32 for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="rimless_loopback" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>rimless_shm</transport_id>
          <transport_id>rimless_udp_loopback</transport_id>
        </userTransports>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
