<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile for runs on one machine (discovery range LOCALHOST: the sim and
     hil profiles, the tests): large camera images through shared memory, UDP only on loopback. Loaded through FASTRTPS_DEFAULT_PROFILES_FILE (the launcher
     sets it when unset). Why: the default 512 KiB shared-memory segment cannot hold one 1280x720 bgr8
     image (2.7 MB), so every image went over fragmented UDP and best-effort subscribers lost about
     two thirds of them (measured: 40-60 of 150 received at 30 Hz; 148-150 of 150 with this file). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_images</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="origami_arm_vs_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_images</transport_id>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
