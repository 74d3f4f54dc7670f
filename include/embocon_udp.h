/*
 * embocon_udp.h: the wire protocol of an EMBOCON plant reached over UDP, version 1.
 *
 * One datagram each way per step. Every field is little-endian; every datagram starts
 * with the 40-byte header and ends with a CRC-32 (IEEE 802.3, as zlib's crc32) of every
 * byte before it. The byte offsets below are the protocol; the structs are a
 * convenience for little-endian targets whose compiler honours the packing.
 */
#ifndef EMBOCON_UDP_H
#define EMBOCON_UDP_H

#include <stddef.h>
#include <stdint.h>

#define EMBU_MAGIC 0x55424D45u /* the bytes 'E' 'M' 'B' 'U' */
#define EMBU_VERSION 1u
#define EMBU_HEADER_LEN 40u
#define EMBU_CRC_LEN 4u
#define EMBU_SETUP_STEP UINT64_MAX /* step of the initial measurement */

/* kinds */
#define EMBU_HELLO 1u       /* executive -> plant, seq 0 */
#define EMBU_HELLO_REPLY 2u /* plant -> executive, seq 0 */
#define EMBU_STEP 3u        /* executive -> plant, seq 1, 2, ... */
#define EMBU_STEP_REPLY 4u  /* plant -> executive */
#define EMBU_PROBE 5u       /* anyone -> plant: the header alone, answered at once */
#define EMBU_PROBE_REPLY 6u /* plant -> prober: the probe's header echoed */

/* step reply flags, hello reply flags */
#define EMBU_HAS_TRUE_STATES 1u
#define EMBU_HAS_TRUE_PARAMETERS 2u

/* hello reply status */
#define EMBU_HELLO_OK 0
#define EMBU_HELLO_CREATE_FAILED 1
#define EMBU_HELLO_BUSY 2

#pragma pack(push, 1)
/* offset 0 */
typedef struct {
    uint32_t magic;   /* 0: EMBU_MAGIC */
    uint16_t version; /* 4: EMBU_VERSION */
    uint16_t kind;    /* 6: EMBU_HELLO ... EMBU_STEP_REPLY */
    uint64_t run_id;  /* 8: chosen by the executive for each run */
    uint64_t step;    /* 16: the step, EMBU_SETUP_STEP for the initial measurement */
    uint64_t seq;     /* 24: 0 for the hello, then one per step request */
    uint64_t send_ns; /* 32: the executive's CLOCK_MONOTONIC at send */
} embu_header;        /* a reply echoes its request's header, except the kind */

/* EMBU_HELLO: header, this, crc (68 bytes) */
typedef struct {
    uint32_t nu, ny, nx, np; /* 40: the executive's counts */
    uint32_t flags;          /* 56: bit 0: send the true values with each reply */
    uint32_t reserved;       /* 60: 0 */
} embu_hello;

/* EMBU_HELLO_REPLY: header, this, then `names` times (uint8 length, bytes), crc */
typedef struct {
    int32_t status;          /* 40: EMBU_HELLO_OK ... */
    uint32_t nu, ny, nx, np; /* 44: the plant's counts */
    uint32_t flags;          /* 60: EMBU_HAS_TRUE_STATES | EMBU_HAS_TRUE_PARAMETERS */
    uint32_t names;          /* 64: 0, or nu + ny: the input names, then the outputs' */
} embu_hello_reply;

/* EMBU_STEP: header, this, double u[nu], crc */
typedef struct {
    uint32_t nu;       /* 40 */
    uint32_t reserved; /* 44: 0 */
} embu_step;           /* u[] at 48 */

/* EMBU_STEP_REPLY: header, this, double y[ny], p[np], x_true[nx_true], p_true[np_true], crc */
typedef struct {
    uint64_t plant_recv_ns; /* 40: the plant's own clock */
    uint64_t plant_send_ns; /* 48: the plant's own clock */
    int32_t status;         /* 56: makeSimStep's return code */
    uint32_t flags;         /* 60: EMBU_HAS_TRUE_STATES | EMBU_HAS_TRUE_PARAMETERS */
    uint32_t ny;            /* 64 */
    uint32_t np;            /* 68 */
    uint32_t nx_true;       /* 72: 0 without true states */
    uint32_t np_true;       /* 76: 0 without true parameters */
} embu_step_reply;          /* vectors at 80 */
#pragma pack(pop)

#define EMBU_STEP_LEN(nu) (48u + 8u * (nu) + EMBU_CRC_LEN)
#define EMBU_STEP_REPLY_LEN(ny, np, nxt, npt) (80u + 8u * ((ny) + (np) + (nxt) + (npt)) + EMBU_CRC_LEN)
#define EMBU_HELLO_LEN 68u

/* CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320) of n bytes. */
static inline uint32_t embu_crc32(const void *data, size_t n)
{
    const uint8_t *b = (const uint8_t *)data;
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        c ^= b[i];
        for (int k = 0; k < 8; k++)
            c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    }
    return ~c;
}

#endif /* EMBOCON_UDP_H */
