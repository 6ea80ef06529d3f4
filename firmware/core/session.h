/// clusterspace firmware: a robot's session with the station: the boot nonce, the session's opening with the
/// station's clock, and the age check of the station's commands.
///
/// A robot draws a random boot nonce at boot (the port's entropy) and reports it in CS_LINK_STATUS. The station
/// opens a session by quoting it in a signed CS_SESSION_OPEN carrying its clock (station_time_us); nothing recorded
/// before the robot's boot can quote it. Commands carry the station time at which they were made. The robot
/// estimates the station's clock as local time + offset: the offset comes from the opening and is raised by every
/// accepted command that shows the station further ahead (a delayed or held packet can only show it behind), and
/// may fall by at most CS_SESSION_DRIFT_PPM of the elapsed local time (the two crystals' drift). A command older
/// than the caller's bound against that estimate is stale: that refuses commands held back and released later.
/// A relay that delays every packet alike, the opening included, shifts the estimate by its delay: one-way time
/// cannot see it. Nothing here blocks or allocates.
#ifndef CS_SESSION_H
#define CS_SESSION_H

#include "cs_common.h"

#define CS_SESSION_DRIFT_PPM 1000u  ///< How fast the station-clock estimate may fall behind local time, ppm.
#define CS_SESSION_TIME_MAX_US 0x3FFFFFFFFFFFFFFFull  ///< Times above this (2^62 us, 146,000 years) are refused.

typedef struct {
    uint32_t boot_nonce;        ///< Drawn at boot, never 0.
    bool open;
    uint64_t opened_station_us; ///< station_time_us of the opening.
    uint64_t opened_local_us;   ///< Local time of the opening.
    int64_t offset_us;          ///< Estimated station time minus local time.
    uint64_t offset_local_us;   ///< Local time when the offset was last set.
    uint32_t openings;          ///< Sessions opened since boot.
} cs_session_t;

/// Starts s with no session and the given boot nonce. Returns CS_OK, or CS_ERR_ARGUMENT for NULL or a nonce of 0.
int cs_session_init(cs_session_t *s, uint32_t boot_nonce);

/// Opens the session (again: a new opening replaces the old one) when quoted_nonce is the boot nonce: the station's
/// clock reads station_time_us at local time local_us. Returns CS_OK; CS_ERR_REJECTED (nothing changed) for another
/// nonce; CS_ERR_ARGUMENT for NULL or a time above CS_SESSION_TIME_MAX_US.
int cs_session_open(cs_session_t *s, uint32_t quoted_nonce, uint64_t station_time_us, uint64_t local_us);

/// The estimated station time at local time local_us (0 without a session, never below 0).
uint64_t cs_session_station_now_us(const cs_session_t *s, uint64_t local_us);

/// Judges a command made at station time station_time_us, received at local time local_us: fresh when it is at most
/// max_age_us older than the estimated station time. A fresh command may raise the estimate (see above).
/// Returns CS_OK (fresh), CS_ERR_STATE (no session), CS_ERR_REJECTED (stale: nothing changed), CS_ERR_ARGUMENT for
/// NULL or a time above CS_SESSION_TIME_MAX_US.
int cs_session_take_command(cs_session_t *s, uint64_t station_time_us, uint64_t local_us, uint64_t max_age_us);

#endif
