<?xml version="1.0" encoding="UTF-8" ?>
<!--
  A Fast DDS profile for ROS 2 (rmw_fastrtps_cpp) nodes on the same host as boxpush:
  user traffic over UDPv4 on 127.0.0.1 only, so every locator such a participant
  advertises is a loopback one.

  Why: RustDDS 0.15.1 (under ros2-client) sizes its datagrams by the path MTU of the
  reader's locators. For a reader on an ordinary interface (MTU 1500 or less) a service
  reply over about 1.3 KB goes out as DATA_FRAG, and RustDDS writes one stray byte into
  every DATA_FRAG that carries inline QoS, as service replies do (the related sample
  identity): Fast DDS drops it, and the reply never arrives. /box_world's
  list_parameters, get_parameters and describe_parameters replies are that large (45
  parameters). With loopback locators the budget is the loopback MTU (64 KB) and the
  reply goes out whole. docs/jazzy.md has the evidence and the upstream location.

  It also asks for a 4 MiB socket receive buffer. The analyst's images are about 2 MB
  each (rgb8), and DDS over UDP sends one as a burst of fragments: with Linux's default
  buffer (208 KiB) a receiver that is not scheduled at once, as on a host busy training,
  loses fragments, and each repair is the same burst, so no image ever completes
  (measured with rclpy beside `boxpush launch` under load: no image in 30 s with the
  default buffer, one every 2.5 s with this one). Linux caps the buffer at
  net.core.rmem_max; raise it where it is lower: sudo sysctl -w net.core.rmem_max=4194304

  Use: FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/config/fastdds_loopback.xml ros2 ...
  (Jazzy reads FASTDDS_DEFAULT_PROFILES_FILE too). Leave ROS_AUTOMATIC_DISCOVERY_RANGE
  unset: LOCALHOST makes rmw_fastrtps set transports of its own over this profile's, and
  the replies are lost again. Not needed for the small topics, the reset service, or the
  agents' and the analyst's parameters.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <receiveBufferSize>4194304</receiveBufferSize>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="boxpush_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
