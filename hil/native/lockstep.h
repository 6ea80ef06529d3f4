/// clusterspace HIL native core: the HIL's end of every robot's lockstep link (docs/lockstep.md): CS_HIL_SENSORS out,
/// CS_HIL_ACTUATORS in, framed by the firmware's own mav_codec.c over the mavgen-generated dialect, so the bytes are
/// the ones the firmware parses and produces.
///
/// One hil_lockstep_t holds up to HIL_MAX_ROBOTS links, each a pair of non-blocking file descriptors (the same
/// connected Unix or TCP stream socket twice, or the two ends of a pair of FIFOs), its sender (system 250, component 1, unsigned) and its parser. A sensor sample is
/// HIL_SAMPLE_FIELDS doubles: sim_time_us, encoder_left_counts, encoder_right_counts, gyro_z_radps,
/// compass_heading_rad, uwb_x_m, uwb_y_m, uwb_valid, radio_rx_bytes_total, can_rx_frames_total (the counts wrap to
/// 32 bits as on the wire). An actuator answer is HIL_ACTUATOR_FIELDS doubles: sim_time_us, left_duty, right_duty,
/// status, radio_tx_bytes_total, can_tx_frames_total.
#ifndef HIL_LOCKSTEP_H
#define HIL_LOCKSTEP_H

#include "cs_constants.h"
#include "hil_native.h"

#define HIL_MAX_ROBOTS CS_HIL_LOCKSTEP_MAX_ROBOTS  ///< CS_MAX_COMMANDED_ROBOTS: all one velocity broadcast commands
#define HIL_SAMPLE_FIELDS 10
#define HIL_ACTUATOR_FIELDS 6
#define HIL_COUNTER_FIELDS 3  ///< crc_errors, other_messages, parse_errors (headers dropped: id, flags or length)

/// Returns sizeof(hil_lockstep_t): the caller allocates that many bytes (any alignment of malloc or numpy).
HIL_API size_t hil_lockstep_sizeof(void);

/// Initialises ls with every link detached. Returns CS_OK or CS_ERR_ARGUMENT for NULL.
HIL_API int hil_lockstep_init(void *ls);

/// Attaches robot index (0-based) to read_fd (answers) and write_fd (sensor messages) with a fresh sender
/// (sequence 0) and parser; the caller keeps owning both. Returns CS_OK or CS_ERR_ARGUMENT (NULL, index out of
/// range, a descriptor < 0).
HIL_API int hil_lockstep_attach(void *ls, int index, int read_fd, int write_fd);

/// Detaches robot index (its firmware was stopped): send and collect skip it. Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_lockstep_detach(void *ls, int index);

/// Encodes sample (HIL_SAMPLE_FIELDS doubles) as robot index's next CS_HIL_SENSORS frame into out, without I/O
/// (the sequence number advances). Returns the frame length, CS_ERR_ARGUMENT or CS_ERR_CAPACITY.
HIL_API int hil_lockstep_encode(void *ls, int index, const double *sample, uint8_t *out, size_t capacity);

/// Feeds received bytes to robot index's parser without I/O and stores each CS_HIL_ACTUATORS completed, in order,
/// as HIL_ACTUATOR_FIELDS doubles in out (at most max_messages; later ones are dropped). Other messages, bad CRCs
/// and stray bytes are counted and skipped. Returns the number of actuator messages or CS_ERR_ARGUMENT.
HIL_API int hil_lockstep_feed(void *ls, int index, const uint8_t *bytes, size_t length, double *out,
                              size_t max_messages);

/// Copies robot index's counters (HIL_COUNTER_FIELDS values) into out. Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_lockstep_counters(const void *ls, int index, uint32_t *out);

/// Writes samples[i * HIL_SAMPLE_FIELDS ...] as a CS_HIL_SENSORS frame to every attached robot i, waiting at most
/// timeout_ms in all for room. Returns CS_OK, or CS_ERR_TIMEOUT / CS_ERR_IO / CS_ERR_CLOSED with *failed set to
/// the robot index (robots before it were written).
HIL_API int hil_lockstep_send(void *ls, const double *samples, int timeout_ms, int *failed);

/// Waits at most timeout_ms until every attached robot has answered with CS_HIL_ACTUATORS for sim_time_us and
/// stores robot i's answer at out[i * HIL_ACTUATOR_FIELDS ...] (rows of detached robots are left as they were).
/// Bytes after the answer stay buffered for the next step. Returns CS_OK, or with *failed set to a robot index:
/// CS_ERR_TIMEOUT (no answer in time), CS_ERR_CLOSED, CS_ERR_IO, CS_ERR_PROTOCOL (an answer for another time).
HIL_API int hil_lockstep_collect(void *ls, uint64_t sim_time_us, int timeout_ms, double *out, int *failed);

#endif
