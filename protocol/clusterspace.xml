<?xml version="1.0"?>
<!-- clusterspace MAVLink 2 dialect: robot telemetry, one broadcast velocity command for the whole cluster, obstacles, HIL lockstep.
     Message ids 42100 and 42102-42108 (free in every dialect shipped with pymavlink 2.4.50; ICAROUS uses 42000-42001);
     42101 was the four-robot CS_VELOCITY_CMD, replaced by CS_VELOCITY_BROADCAST: retired, never reused.
     Frames as in docs/design.md: global frame x east, y north, metres; headings counter-clockwise from +x, radians,
     wrapped to (-pi, pi]. Every float is IEEE 754 single precision, little-endian on the wire. -->
<mavlink>
  <include>common.xml</include>
  <version>4</version>
  <dialect>0</dialect>
  <enums>
    <enum name="CS_ROBOT_STATUS" bitmask="true">
      <description>Status and fault flags of one robot (CS_ROBOT_STATE.status).</description>
      <entry value="1" name="CS_ROBOT_STATUS_FAILSAFE">
        <description>Failsafe: no valid velocity command for longer than the command timeout, the robot is stopping or stopped.</description>
      </entry>
      <entry value="2" name="CS_ROBOT_STATUS_AVOIDANCE_ACTIVE">
        <description>Obstacle avoidance is adding a repulsive command (some obstacle is closer than its influence radius R).</description>
      </entry>
      <entry value="4" name="CS_ROBOT_STATUS_INSIDE_COLLISION_RADIUS">
        <description>Emergency: the robot is inside some obstacle's collision radius r (d &lt;= r); full repulsion is applied.</description>
      </entry>
      <entry value="8" name="CS_ROBOT_STATUS_ESTIMATOR_DEGRADED">
        <description>Pose estimator degraded: no UWB fix within the estimator's timeout or a sensor read failed.</description>
      </entry>
      <entry value="16" name="CS_ROBOT_STATUS_ARMED">
        <description>Motors armed (COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM param1 = 1).</description>
      </entry>
      <entry value="32" name="CS_ROBOT_STATUS_SENSOR_FAULT">
        <description>A sensor read failed on the last control tick (no encoders: motors at zero); also set while no HIL sensor data has arrived.</description>
      </entry>
    </enum>
    <enum name="CS_SYSTEM_ID">
      <description>MAVLink system ids with a fixed role. Robots are systems 1 to 32, the robots CS_VELOCITY_BROADCAST carries (robot_mask).</description>
      <entry value="250" name="CS_SYSTEM_ID_POSITIONING">
        <description>The positioning system that sends CS_TARGET_FIX (component CS_COMPONENT_ID_POSITIONING); in HIL also the harness's end of the lockstep links (CS_HIL_SENSORS).</description>
      </entry>
      <entry value="255" name="CS_SYSTEM_ID_STATION">
        <description>The station (component CS_COMPONENT_ID_STATION): the only sender of CS_VELOCITY_BROADCAST, CS_OBSTACLE and CS_SESSION_OPEN that robots obey.</description>
      </entry>
    </enum>
    <enum name="CS_COMPONENT_ID">
      <description>MAVLink component ids of the nodes with a fixed role.</description>
      <entry value="1" name="CS_COMPONENT_ID_POSITIONING">
        <description>The positioning system and the HIL harness (with CS_SYSTEM_ID_POSITIONING).</description>
      </entry>
      <entry value="190" name="CS_COMPONENT_ID_STATION">
        <description>The station (with CS_SYSTEM_ID_STATION); the value of MAV_COMP_ID_MISSIONPLANNER.</description>
      </entry>
    </enum>
    <enum name="CS_CAN_PRIORITY">
      <description>Priority classes of the CAN FD mapping: bits 28..26 of the 29-bit identifier, 0 highest (protocol/README.md). Which message takes which class: protocol/constants.toml [can_priority].</description>
      <entry value="1" name="CS_CAN_PRIORITY_HIL">
        <description>HIL lockstep messages.</description>
      </entry>
      <entry value="2" name="CS_CAN_PRIORITY_COMMAND">
        <description>Commands that move, stop or arm robots: CS_VELOCITY_BROADCAST, COMMAND_LONG, CS_SESSION_OPEN.</description>
      </entry>
      <entry value="4" name="CS_CAN_PRIORITY_TELEMETRY">
        <description>Telemetry, link diagnostics and the obstacle list: CS_ROBOT_STATE, CS_LINK_STATUS, CS_OBSTACLE.</description>
      </entry>
      <entry value="6" name="CS_CAN_PRIORITY_BULK">
        <description>Everything else: heartbeats, parameters, acknowledgements, target fixes.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="42100" name="CS_ROBOT_STATE">
      <description>Robot state telemetry, sent by each robot to the station at the telemetry rate (TELEM_HZ): what the station's control loop needs and no more (14 bytes of payload). Diagnostics (drop counters, CPU load) travel in CS_LINK_STATUS.</description>
      <field type="float" name="x_m" units="m">Estimated x position (east), global frame, metres.</field>
      <field type="float" name="y_m" units="m">Estimated y position (north), global frame, metres.</field>
      <field type="int16_t" name="heading_cdeg" units="cdeg">Estimated heading, counter-clockwise from +x, centidegrees (resolution 0.01 deg = 0.17 mrad), in [-18000, 18000]; INT16_MIN when the estimate is not finite.</field>
      <field type="uint16_t" name="status" enum="CS_ROBOT_STATUS" display="bitmask">Status and fault flags (CS_ROBOT_STATUS bits).</field>
      <field type="uint16_t" name="cmd_seq">Sequence number (CS_VELOCITY_BROADCAST.seq) of the last velocity command the robot accepted, count.</field>
    </message>
    <message id="42102" name="CS_OBSTACLE">
      <description>One entry of the station's obstacle list (capacity 8), one message per entry; the whole list is sent as entries index = 0..count-1. Avoidance field of eq. 27-30: d^2 = ((x-xa)/nu)^2 + ((y-ya)/xi)^2 with R &gt; r &gt; 0.</description>
      <field type="uint64_t" name="station_time_us" units="us">Station time when the list was sent, microseconds; all entries of one list carry the same value.</field>
      <field type="float" name="x_m" units="m">Obstacle centre x (east), global frame, metres (xa).</field>
      <field type="float" name="y_m" units="m">Obstacle centre y (north), global frame, metres (ya).</field>
      <field type="float" name="influence_radius_m" units="m">Influence radius R, metres: avoidance acts for r &lt; d &lt; R.</field>
      <field type="float" name="collision_radius_m" units="m">Collision radius r, metres, 0 &lt; r &lt; R; d &lt;= r is an emergency.</field>
      <field type="float" name="nu">Axis scale nu of the x term in d, dimensionless, &gt; 0 (1 for a circle).</field>
      <field type="float" name="xi">Axis scale xi of the y term in d, dimensionless, &gt; 0 (1 for a circle).</field>
      <field type="uint16_t" name="age_ms" units="ms">Time since the obstacle was last observed, milliseconds, saturates at 65535.</field>
      <field type="uint8_t" name="obstacle_id">Obstacle identifier, stable while the obstacle is tracked.</field>
      <field type="uint8_t" name="index">Index of this entry in the list, 0..count-1.</field>
      <field type="uint8_t" name="count">Number of entries in the list, 0..8 (0: the list is empty, the other fields are ignored).</field>
    </message>
    <message id="42103" name="CS_HIL_SENSORS">
      <description>HIL lockstep: simulated sensor readings from the HIL world to one robot's firmware for one simulation step.</description>
      <field type="uint64_t" name="sim_time_us" units="us">Simulated time of the readings, microseconds.</field>
      <field type="int32_t" name="encoder_left_counts">Cumulative left encoder count, counts, wraps as int32, positive forward.</field>
      <field type="int32_t" name="encoder_right_counts">Cumulative right encoder count, counts, wraps as int32, positive forward.</field>
      <field type="float" name="gyro_z_radps" units="rad/s">Gyro z rate, radians per second, counter-clockwise positive.</field>
      <field type="float" name="compass_heading_rad" units="rad">Compass heading, counter-clockwise from +x (east), radians, in (-pi, pi].</field>
      <field type="float" name="uwb_x_m" units="m">UWB position fix x (east), global frame, metres; meaningful only when uwb_valid = 1.</field>
      <field type="float" name="uwb_y_m" units="m">UWB position fix y (north), global frame, metres; meaningful only when uwb_valid = 1.</field>
      <field type="uint8_t" name="uwb_valid">1 when this step carries a new UWB fix, 0 otherwise.</field>
      <extensions/>
      <field type="uint32_t" name="radio_rx_bytes_total" units="bytes">Radio bytes the HIL has written to this robot's radio connection so far (lockstep: the firmware reads its radio until its own received total reaches this before the tick), bytes, wraps at 2^32.</field>
      <field type="uint32_t" name="can_rx_frames_total">CAN frames the HIL bus has delivered to this robot's CAN connection so far (lockstep, as radio_rx_bytes_total), count, wraps at 2^32.</field>
    </message>
    <message id="42104" name="CS_HIL_ACTUATORS">
      <description>HIL lockstep: one robot's motor duty cycles, the answer to the CS_HIL_SENSORS of sim_time_us.</description>
      <field type="uint64_t" name="sim_time_us" units="us">sim_time_us of the CS_HIL_SENSORS message this answers, microseconds.</field>
      <field type="float" name="left_duty">Left motor duty cycle, dimensionless, in [-1, 1], positive drives forward.</field>
      <field type="float" name="right_duty">Right motor duty cycle, dimensionless, in [-1, 1], positive drives forward.</field>
      <field type="uint16_t" name="status" enum="CS_ROBOT_STATUS" display="bitmask">Status and fault flags (CS_ROBOT_STATUS bits) at this step.</field>
      <extensions/>
      <field type="uint32_t" name="radio_tx_bytes_total" units="bytes">Radio bytes the firmware has written to its radio connection so far, this step's included (written before this message; the HIL reads the radio until its received total reaches this), bytes, wraps at 2^32.</field>
      <field type="uint32_t" name="can_tx_frames_total">CAN frames the firmware has written to its CAN connection so far, this step's included (lockstep, as radio_tx_bytes_total), count, wraps at 2^32.</field>
    </message>
    <message id="42105" name="CS_TARGET_FIX">
      <description>A position fix of the target from the positioning system (system id 250), signed with the positioning system's own key (not the link key); the station accepts it only with a good signature and a signing time inside its window.</description>
      <field type="uint64_t" name="time_us" units="us">Time of the fix on the positioning system's clock, microseconds (in HIL: simulated time); informative: the station orders and ages fixes by their signing time.</field>
      <field type="float" name="x_m" units="m">Target position x (east), global frame, metres; meaningful only when valid = 1.</field>
      <field type="float" name="y_m" units="m">Target position y (north), global frame, metres; meaningful only when valid = 1.</field>
      <field type="uint8_t" name="valid">1 when the fix holds a position, 0 when the positioning system lost the target (x_m and y_m are ignored).</field>
      <field type="uint8_t" name="quality" units="%">Fix quality, percent (0..100, 100 best); 0 with valid = 0.</field>
    </message>
    <message id="42106" name="CS_LINK_STATUS">
      <description>Link, session and load diagnostics of one node: a robot sends it (signed) on its first control tick, after each session opening and with every LSTAT_PERIOD-th heartbeat (1 Hz: every one, by default); the station writes its own into its .tlog. Every counter counts since boot (the station: since start), wraps at 2^32.</description>
      <field type="uint64_t" name="time_us" units="us">Sender's time (robot: since boot, in HIL lockstep simulated time; station: its clock), microseconds.</field>
      <field type="uint64_t" name="session_time_us" units="us">station_time_us of the CS_SESSION_OPEN that opened the robot's session, microseconds; 0 while no session is open (the station: 0).</field>
      <field type="uint32_t" name="boot_nonce">Random number the robot drew at boot (never 0); the station must quote it in CS_SESSION_OPEN. The station: 0.</field>
      <field type="uint32_t" name="rx_crc_errors">Received frames dropped for a bad CRC, count.</field>
      <field type="uint32_t" name="rx_unsigned">Received unsigned packets rejected by the signing policy, count.</field>
      <field type="uint32_t" name="rx_bad_signature">Received packets rejected for a wrong signature, count.</field>
      <field type="uint32_t" name="rx_replayed">Received signed packets rejected as replays (timestamp not increasing for their stream), count.</field>
      <field type="uint32_t" name="rx_stale">Robot: velocity commands older than CMD_MAX_AGE; station: target fixes whose signing time is outside its window, count.</field>
      <field type="uint32_t" name="rx_old_session">Robot: packets of no session opened since boot (before the opening, older than it, or a CS_SESSION_OPEN quoting another boot's nonce); station: new streams older than its window, count.</field>
      <field type="uint32_t" name="rx_unknown_msgid">Frame headers with a message id outside the dialect, dropped at the header, count.</field>
      <field type="uint32_t" name="rx_bad_flags">Frame headers with unknown incompatibility flags, dropped at the header, count.</field>
      <field type="uint32_t" name="rx_bad_length">Frame headers whose payload length is impossible for their message id (0 or above its longest), dropped at the header, count.</field>
      <field type="uint32_t" name="rx_can_gaps">CAN FD frames lost to sequence gaps of their source, count.</field>
      <field type="uint32_t" name="rx_streams_full">Signed packets of a new stream refused because the stream table was full, count.</field>
      <field type="uint32_t" name="fixes_rejected">Robot: UWB fixes its estimator rejected (innovation gate); station: target fixes rejected for any reason (unsigned, bad signature, replayed, stale, implausible, wrong sender), count.</field>
      <field type="uint16_t" name="cpu_load" units="d%">Robot: control-loop CPU load, decipercent (0..1000 = 0..100 %); station: 0.</field>
    </message>
    <message id="42107" name="CS_SESSION_OPEN">
      <description>Station to one robot: opens a session of the robot's present boot (it quotes the boot nonce of the robot's CS_LINK_STATUS) and gives the robot the station's clock. Signed; the robot arms only on this message with arm = 1. Packets signed before it are refused afterwards.</description>
      <field type="uint64_t" name="station_time_us" units="us">Station time when sent, microseconds: the clock of CS_VELOCITY_BROADCAST.station_time_us, from which the robot judges a command's age.</field>
      <field type="uint32_t" name="boot_nonce">The boot nonce of the robot's CS_LINK_STATUS; a robot refuses any other value.</field>
      <field type="uint8_t" name="target_system">System id of the robot.</field>
      <field type="uint8_t" name="arm">1: open the session and arm; 0: open it disarmed (parameters and commands accepted, motors off).</field>
    </message>
    <message id="42108" name="CS_VELOCITY_BROADCAST">
      <description>Broadcast velocity command from the station: one global-frame velocity per robot of a cluster of up to 32 robots (system ids 1..32), in fixed point. The robot with system id k reads elements 2(k-1) (east) and 2(k-1)+1 (north) when bit k-1 of robot_mask is set. The elements above the highest id in the mask are zero, so MAVLink 2 trims them from the wire: a cluster with ids 1..N costs at most 14 + 4 N payload bytes. Replaces CS_VELOCITY_CMD (id 42101: four robots, float; retired, the id is not reused).</description>
      <field type="uint64_t" name="station_time_us" units="us">Station time when the command was computed, microseconds (station clock; in HIL lockstep: simulated time); a robot refuses a command older than CMD_MAX_AGE on its estimate of this clock.</field>
      <field type="uint32_t" name="robot_mask" display="bitmask">Bit k-1 set: the elements of the robot with system id k hold its command; a robot whose bit is clear takes nothing from this message.</field>
      <field type="uint16_t" name="seq">Command sequence number, count, increases by 1 per command and wraps at 65535.</field>
      <field type="int16_t[64]" name="velocity_mmps" units="mm/s">Commanded global velocities, millimetres per second (resolution 1 mm/s, range -32.768 to 32.767 m/s): element 2(k-1) is the x (east) and element 2(k-1)+1 the y (north) velocity of the robot with system id k.</field>
    </message>
  </messages>
</mavlink>
