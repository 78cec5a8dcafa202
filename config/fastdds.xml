<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile for the rig and external profiles: large camera images through
     shared memory between the nodes of one machine, UDP on every interface for the others. Loaded through FASTRTPS_DEFAULT_PROFILES_FILE (the launcher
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
      <transport_id>udp_any</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="origami_arm_vs" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_images</transport_id>
        <transport_id>udp_any</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
