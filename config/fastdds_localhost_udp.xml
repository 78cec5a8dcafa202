<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile for graphs on one machine that carry no camera images and whose
     nodes may be killed (make soak: marker poses straight from the simulator, SIGKILL and respawn):
     UDP on 127.0.0.1 only, no shared memory. Why: with the shared-memory transport a node respawned
     after a SIGKILL can come back deaf. Seen once in 16 kills in the soak: the new process logged
     "RTPS_TRANSPORT_SHM Error: Failed init_port fastrtps_port<N>: open_and_lock_file failed" and
     never heard another participant (upstream reports of stale shared-memory ports after a crash:
     eProsima/Fast-DDS#5737, #6117). Without images UDP loopback costs nothing that matters.
     For the image path keep config/fastdds_localhost.xml (a 2.7 MB frame needs the shared memory). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="origami_arm_vs_localhost_udp" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
