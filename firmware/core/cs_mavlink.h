/// clusterspace firmware: the one place that configures and includes the mavgen-generated MAVLink 2 headers
/// (build/generated/c/clusterspace/mavlink.h, generated from protocol/clusterspace.xml at build time).
///
/// Configuration, so that the generated helpers hold no hidden state:
/// - MAVLINK_HELPER is `static inline`, so every translation unit may include this header.
/// - The channel API (mavlink_parse_char, mavlink_msg_*_pack with a channel, mavlink_get_channel_status) keeps a
///   static status array per channel. It is disabled: mavlink_get_channel_status and mavlink_get_channel_buffer
///   are mapped to functions that are declared but never defined, so any use fails at link time naming
///   cs_mavlink_channel_api_is_disabled. Use mav_codec.h (explicit instances) or the *_pack_status,
///   *_encode_status and mavlink_frame_char_buffer functions with a caller-owned mavlink_status_t instead.
/// - Warnings: the generated headers are not clean under the firmware's flags. gcc 12 reports
///   -Waddress-of-packed-member (common.xml helpers take addresses of packed members; correct on the little-endian,
///   unaligned-access-capable targets used here: x86-64, Cortex-M4), -Wpedantic (anonymous unions in
///   mavlink_types.h are C11; common.xml enums exceed int) and -Wconversion/-Wfloat-conversion/-Wdouble-promotion
///   (implicit narrowing in checksum.h, mavlink_sha256.h, mavlink_helpers.h, mavlink_conversions.h). Exactly these
///   are disabled for the generated headers only, between push and pop below; our own code keeps every warning.
#ifndef CS_MAVLINK_H
#define CS_MAVLINK_H

#include <stdint.h>

#define MAVLINK_HELPER static inline
#define MAVLINK_GET_CHANNEL_STATUS
#define MAVLINK_GET_CHANNEL_BUFFER

struct __mavlink_status;
struct __mavlink_message;
/// Never defined: a reference to it means code used mavgen's static per-channel state (see above).
struct __mavlink_status *cs_mavlink_channel_api_is_disabled(uint8_t chan);
/// Never defined: a reference to it means code used mavgen's static per-channel buffers (see above).
struct __mavlink_message *cs_mavlink_channel_buffer_is_disabled(uint8_t chan);
#define mavlink_get_channel_status(chan) cs_mavlink_channel_api_is_disabled(chan)
#define mavlink_get_channel_buffer(chan) cs_mavlink_channel_buffer_is_disabled(chan)

#if (__GNUC__ + 0) < 4
/* Only gcc and clang build the firmware. cppcheck, which defines neither, stops here: it analyses our code, not
   mavgen's (the generated headers do not parse without __GNUC__ and raise notes about their own pointer casts). */
#else
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wfloat-conversion"
#pragma GCC diagnostic ignored "-Wdouble-promotion"
#pragma GCC diagnostic ignored "-Wsign-conversion"
#if defined(__clang__)
#pragma GCC diagnostic ignored "-Wc11-extensions"
#pragma GCC diagnostic ignored "-Wimplicit-int-conversion"
#pragma GCC diagnostic ignored "-Wimplicit-float-conversion"
#else
#pragma GCC diagnostic ignored "-Waddress-of-packed-member"
#endif
#endif

#include "clusterspace/mavlink.h"

#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
#endif /* __CPPCHECK__ */

#endif
