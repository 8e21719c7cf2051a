/* protocol.h - the serial link between the firmware and the host (HC-06 telemetry, commands,
 * acknowledgements, and the sensor/telemetry exchange of processor-in-the-loop runs).
 *
 * Frame on the wire: COBS( type | payload | crc16 ) followed by a 0x00 delimiter. crc16 is
 * CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over type and payload, little-endian. Payload
 * layouts (little-endian, packed) are generated from one Python definition (codegen/protocol.py)
 * into firmware/generated/protocol_msgs.h and used by host/link on the Python side.
 * The decoder never blocks and survives any byte stream: it resynchronises on the next 0x00. */
#ifndef PROTOCOL_H
#define PROTOCOL_H

#include <stddef.h>
#include <stdint.h>
#include "app.h"
#include "protocol_msgs.h"     /* generated: PROTO_VERSION, PROTO_MSG_* ids, payload sizes,
                                 * PROTO_MAX_PAYLOAD (codegen/protocol.py MAX_PAYLOAD) */

/* Worst-case encoded frame: type + payload + crc, COBS overhead, delimiter. */
#define PROTO_MAX_FRAME (1 + PROTO_MAX_PAYLOAD + 2 + (1 + PROTO_MAX_PAYLOAD + 2) / 254 + 1 + 1)

typedef struct {
    uint8_t type;               /* PROTO_MSG_* */
    uint8_t len;                /* payload bytes */
    uint8_t payload[PROTO_MAX_PAYLOAD];
} proto_msg_t;

typedef struct {
    uint32_t frames_ok;         /* valid frames delivered */
    uint32_t crc_errors;        /* frames dropped for a bad checksum */
    uint32_t malformed;         /* frames dropped: bad COBS, too short, unknown type, wrong length */
    uint32_t overruns;          /* frames dropped for exceeding PROTO_MAX_FRAME */
} proto_stats_t;

typedef struct {
    uint8_t buf[PROTO_MAX_FRAME];
    uint16_t n;
    uint8_t overrun;            /* discarding until the next delimiter */
    proto_stats_t stats;
} proto_decoder_t;

/* Board-measured loop timing carried in telemetry. */
typedef struct {
    uint32_t fusion_us;         /* last fusion step */
    uint32_t control_us;        /* last control step */
    uint32_t max_tick_us;       /* worst tick since boot */
    uint32_t deadline_misses;
} proto_timing_t;

void proto_decoder_init(proto_decoder_t *d);
/* Feeds one received byte. Returns 1 and fills *msg when a complete, valid frame ended. */
int proto_decoder_feed(proto_decoder_t *d, uint8_t byte, proto_msg_t *msg);
/* Encodes msg into out (cap bytes). Returns the frame length including the delimiter, 0 if it
 * does not fit or msg->len > PROTO_MAX_PAYLOAD. */
size_t proto_frame(const proto_msg_t *msg, uint8_t *out, size_t cap);
uint16_t proto_crc16(const uint8_t *data, size_t len, uint16_t crc);

/* Firmware -> host. */
void proto_pack_hello(proto_msg_t *msg);
void proto_pack_telemetry(const app_output_t *out, const imu_sample_t *raw,
                          const encoder_sample_t *enc, const proto_timing_t *timing,
                          const proto_stats_t *link, uint32_t seq, proto_msg_t *msg);
/* Applies a host command (start, stop, reset fault, feedback, controller, trajectory,
 * calibration, spin-in-place, hello request) to the app. Fills *ack (PROTO_MSG_ACK carrying the
 * command type and a status: 0 accepted, <0 rejected) and returns 1; returns 0 for messages that
 * are not commands (the caller handles SENSOR itself). */
int proto_handle_command(app_t *app, const proto_msg_t *cmd, proto_msg_t *ack);
/* Firmware -> host while the log mode has PROTO_LOG_MODE_IMU_RAW: one raw sample of tick. */
void proto_pack_imu_raw(uint32_t tick, const imu_sample_t *raw, proto_msg_t *msg);
/* SET_LOG_MODE, which is the board loop's business (the app has no log mode): when cmd is one,
 * stores the new mode in *mode if it is valid (PROTO_LOG_MODE_* bits), fills *ack and returns 1;
 * returns 0 for any other message. */
int proto_handle_log_mode(const proto_msg_t *cmd, uint8_t *mode, proto_msg_t *ack);
/* Host -> firmware in PIL runs: one 50 Hz sample. Returns 0, or -1 if msg is not a valid SENSOR. */
int proto_unpack_sensor(const proto_msg_t *msg, uint32_t *tick, imu_sample_t *imu,
                        encoder_sample_t *enc, float truth[3], uint8_t *has_truth);

#endif
