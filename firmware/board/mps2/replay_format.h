/* replay_format.h - the binary files of the QEMU replay (firmware-replay.elf): raw little-endian
 * structs exactly as the core declares them, so the host writes them with numpy and the firmware
 * reads them with one memcpy. The layouts are the same on x86-64 and ARM EABI (only 4-byte
 * floats/ints, no padding); the static asserts and the header's size fields check that. */
#ifndef REPLAY_FORMAT_H
#define REPLAY_FORMAT_H

#include <stdint.h>
#include "app.h"

#define REPLAY_IN_MAGIC  0x4952574Eu    /* "NWRI" */
#define REPLAY_OUT_MAGIC 0x4F52574Eu    /* "NWRO" */
#define REPLAY_VERSION 2u              /* 2: the estimator byte */
#define REPLAY_DEFAULT 0xFFu            /* header field: keep the app's default */

typedef struct {
    uint32_t magic, version, n_records;
    uint32_t record_size;               /* sizeof(replay_record_t) */
    uint32_t imu_size, enc_size, out_size;  /* sizeof imu_sample_t, encoder_sample_t, app_output_t */
    uint8_t feedback, controller, trajectory, use_truth;   /* REPLAY_DEFAULT or a value */
    uint8_t estimator;                  /* estimator_kind_t, or REPLAY_DEFAULT */
    uint8_t reserved[3];                /* zero */
} replay_in_header_t;

typedef struct {
    imu_sample_t imu;
    encoder_sample_t enc;
    float truth[3];
} replay_record_t;

typedef struct {
    uint32_t magic, version, n_records, out_size;
} replay_out_header_t;

typedef char replay_assert_hdr[(sizeof(replay_in_header_t) == 36u) ? 1 : -1];
typedef char replay_assert_imu[(sizeof(imu_sample_t) == 36u) ? 1 : -1];
typedef char replay_assert_enc[(sizeof(encoder_sample_t) == 8u) ? 1 : -1];
typedef char replay_assert_rec[(sizeof(replay_record_t) == 56u) ? 1 : -1];

#endif
