<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of the project (scripts/env.sh loads it for
  NCTF_DISCOVERY=localhost and subnet; fastdds_loopback_udp.xml has the same settings for
  loopback). docs/faults.md, "Fast DDS profile", has what each setting does and measured.

  leaseDuration 5 s (Fast DDS default 20 s), announced every 1 s: a participant that dies
  without saying so (SIGKILL, a crash) is dropped by the others after 5 s instead of 20,
  so its readers stop being served by the reliable writers of the per-sample streams
  (measured: a SIGKILLed subscriber stayed listed 20.0 s with the default, 4.8 s with this).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="nctf_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>5</sec></leaseDuration>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
