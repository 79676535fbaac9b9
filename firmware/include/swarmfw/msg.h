/*
 * Messages of the swarm protocol: what robots and the base station say to each other.
 *
 * A message is a byte string of fixed-width little-endian fields:
 *
 *   byte 0  version   MSG_VERSION; anything else is refused (a foreign or newer protocol)
 *   byte 1  type      enum msg_type
 *   byte 2  body      the type's fields, in the order listed below
 *
 * A message travels in fragments (swarmfw/frag.h) and reaches the other side whole or not at
 * all (CRC over the whole message), so the body carries no checksum of its own. Messages that
 * fit one fragment (at most MSG_SINGLE_MAX_BYTES = 24 bytes: 32 - 6 fragment header - 2 CRC)
 * are the cheap ones; every type but band record and detection map is sized to fit.
 *
 * Bodies (offsets from byte 2; u = unsigned, i = signed, LE; "u48" is the low 6 bytes of a u64):
 *
 *   MSG_TYPE_HEARTBEAT (8 B)            u32 seq, u8 state, u8 battery_percent (0..100, 255:
 *                                        unknown), u16 records_held
 *   MSG_TYPE_POSITION_REQUEST (2 B)     u16 seq (echoed by the reply)
 *   MSG_TYPE_POSITION_REPLY (21 B)      u8 robot_id (whose pose), u16 seq, i32 x_mm, i32 y_mm
 *                                        (each within +-MSG_POSITION_MM_MAX),
 *                                        i16 heading_cdeg (hundredths of a degree,
 *                                        -18000..17999, counter-clockwise from +x),
 *                                        u64 fix_us (swarm time of the fix)
 *   MSG_TYPE_TIME_BEACON (10 B)         u64 swarm_us (the base station's swarm time at the start
 *                                        of the frame that carries this beacon), u16 seq
 *   MSG_TYPE_BAND_RECORD (18 B + bands) u64 start_us (swarm time of the record's first
 *                                        sample), i32 x_mm, i32 y_mm, u16 record_seq, then the
 *                                        packed bands record of swarmfw/bands.h (up to
 *                                        BANDS_PACKED_MAX_BYTES), checked as
 *                                        bands_record_unpack() would (msg_bands_check()) without
 *                                        unpacking it: no 2 KB struct on the stack
 *   MSG_TYPE_SAMPLE (22 B at M = 4)     u16 sample_index, u48 start_us (the record's swarm start
 *                                        time), i16 x_mm, i16 y_mm, i8 exp, u8 M (1..4), then M
 *                                        x i16 mant: phi_i = mant_i * 2^exp
 *   MSG_TYPE_NACK (3 B + mask)          u8 target_sender, u8 target_message_id, u8 count
 *                                        (1..FRAG_FRAGMENTS_MAX), then ceil(count / 8) bytes of
 *                                        the missing set: bit (i % 8) of byte i / 8 is fragment
 *                                        i; at least one bit set, none at or above count
 *   MSG_TYPE_DETECTION_MAP (12 B + data) u16 cells_x, u16 cells_y (the grid, cell index
 *                                        = j * cells_x + i, i along x), u32 first_cell, u16
 *                                        cell_count (cells this message covers, from
 *                                        first_cell, within the grid), u8 encoding, u8 reserved
 *                                        (0), then MSG_MAP_BITMAP: ceil(cell_count / 8) bytes,
 *                                        bit set = flagged, LSB first; or MSG_MAP_RUNS: u16
 *                                        runs, alternately not flagged / flagged, starting
 *                                        with not flagged (a run may be 0 only as the first),
 *                                        summing to cell_count. A whole 100 x 100 map is a
 *                                        1262-byte bitmap message; larger maps go in parts.
 *
 * Types 9..MSG_TYPE_MAX are reserved for what comes next (estimation messages); msg_parse()
 * refuses them with FW_ERR_NOT_SUPPORTED until they are defined here. The parse functions
 * check every field: exact lengths, enum values, ranges. Pointers in a parsed struct point
 * into the parsed buffer (no copy): they stay valid as long as that buffer does.
 */
#ifndef SWARMFW_MSG_H
#define SWARMFW_MSG_H

#include <stdint.h>

/* A position reply's coordinates lie within +-this (mm): 32.8 m, more than any plate, and
 * a coordinate in um still fits an int32. */
#define MSG_POSITION_MM_MAX 32767
#define MSG_VERSION 1
#define MSG_HEADER_BYTES 2
#define MSG_SINGLE_MAX_BYTES 24   /* largest message that fits one fragment */
#define MSG_MAX_BYTES 2104        /* largest message (FRAG_MESSAGE_MAX_BYTES) */
#define MSG_TYPE_MAX 15           /* types 1..15 exist on the wire; 9..15 are reserved */
#define MSG_SAMPLE_MODES_MAX 4    /* phi_1..phi_M in one sample packet */
#define MSG_NACK_MASK_MAX_BYTES 11 /* ceil(FRAG_FRAGMENTS_MAX / 8) */

/* Message sizes (header included). */
#define MSG_HEARTBEAT_BYTES 10
#define MSG_POSITION_REQUEST_BYTES 4
#define MSG_POSITION_REPLY_BYTES 23
#define MSG_TIME_BEACON_BYTES 12
#define MSG_BAND_RECORD_PREFIX_BYTES 20 /* header + body before the packed bands */
#define MSG_BAND_RECORD_MAX_BYTES 2091  /* prefix + BANDS_PACKED_MAX_BYTES */
#define MSG_SAMPLE_PREFIX_BYTES 16      /* header + body before the mantissas */
#define MSG_NACK_PREFIX_BYTES 5
#define MSG_MAP_PREFIX_BYTES 14
#define MSG_MAP_MAX_CELLS 16000         /* cells of one detection map message (2000 B bitmap) */

enum msg_type {
	MSG_TYPE_HEARTBEAT = 1,
	MSG_TYPE_POSITION_REQUEST = 2,
	MSG_TYPE_POSITION_REPLY = 3,
	MSG_TYPE_TIME_BEACON = 4,
	MSG_TYPE_BAND_RECORD = 5,
	MSG_TYPE_SAMPLE = 6,
	MSG_TYPE_NACK = 7,
	MSG_TYPE_DETECTION_MAP = 8,
};

enum msg_map_encoding {
	MSG_MAP_BITMAP = 0,
	MSG_MAP_RUNS = 1,
};

struct msg_heartbeat {
	uint32_t seq;
	uint8_t state;
	uint8_t battery_percent; /* 0..100, 255: unknown */
	uint16_t records_held;
};

struct msg_position_request {
	uint16_t seq;
};

struct msg_position_reply {
	uint8_t robot_id;
	uint16_t seq;
	int32_t x_mm;
	int32_t y_mm;
	int16_t heading_cdeg; /* -18000..17999 */
	uint64_t fix_us;
};

struct msg_time_beacon {
	uint64_t swarm_us;
	uint16_t seq;
};

struct msg_band_record {
	uint64_t start_us;
	int32_t x_mm;
	int32_t y_mm;
	uint16_t record_seq;
	const uint8_t *bands;  /* packed bands record (swarmfw/bands.h) */
	uint16_t bands_len;
};

struct msg_sample {
	uint16_t sample_index;
	uint64_t start_us; /* < 2^48 */
	int16_t x_mm;
	int16_t y_mm;
	int8_t exp;
	uint8_t modes; /* M, 1..MSG_SAMPLE_MODES_MAX */
	int16_t mant[MSG_SAMPLE_MODES_MAX];
};

struct msg_nack {
	uint8_t target_sender;
	uint8_t target_message_id;
	uint8_t count;
	uint8_t missing[MSG_NACK_MASK_MAX_BYTES]; /* bit i % 8 of byte i / 8: fragment i missing */
};

struct msg_detection_map {
	uint16_t cells_x;
	uint16_t cells_y;
	uint32_t first_cell;
	uint16_t cell_count;
	uint8_t encoding; /* enum msg_map_encoding */
	const uint8_t *data; /* bitmap bytes or u16 LE runs */
	uint16_t data_len;
};

/* One message of any type: `type` says which member of `u` holds it. */
struct msg {
	uint8_t type; /* enum msg_type */
	union {
		struct msg_heartbeat heartbeat;
		struct msg_position_request position_request;
		struct msg_position_reply position_reply;
		struct msg_time_beacon time_beacon;
		struct msg_band_record band_record;
		struct msg_sample sample;
		struct msg_nack nack;
		struct msg_detection_map detection_map;
	} u;
};

/*
 * Packs `m` into buf[0..cap-1] and sets *len. Every field is checked first, as msg_parse()
 * would check it. A band record's `bands` may already lie at buf + MSG_BAND_RECORD_PREFIX_BYTES
 * (packed there by bands_record_pack() to save a copy): it is then left in place.
 * Returns FW_OK; FW_ERR_INVALID_ARG for NULL pointers or a field out of range (nothing is
 * written); FW_ERR_NOT_SUPPORTED for a reserved or unknown type; FW_ERR_NO_MEMORY when cap is
 * too small.
 */
int32_t msg_pack(const struct msg *m, uint8_t *buf, uint16_t cap, uint16_t *len);

/*
 * Parses a whole message. Returns FW_OK; FW_ERR_INVALID_ARG for NULL pointers, a wrong
 * version, a wrong length for the type, or any field out of range (then *m is zeroed);
 * FW_ERR_NOT_SUPPORTED for type 0, a reserved type or a type above MSG_TYPE_MAX.
 */
int32_t msg_parse(const uint8_t *buf, uint16_t len, struct msg *m);

/* The type of a message from its header alone (version checked, length >= 2, type defined).
 * Returns FW_OK, FW_ERR_INVALID_ARG or FW_ERR_NOT_SUPPORTED as msg_parse(). */
int32_t msg_type_get(const uint8_t *buf, uint16_t len, uint8_t *type);

/*
 * Checks a packed bands record (swarmfw/bands.h) without unpacking it, by the rules of
 * bands_record_unpack(): format version 1, 1..BANDS_MAX bands, log2(nfft) <= 15, each band
 * 1..BANDS_MAX_BINS_PER_BAND bins within nfft / 2 + 1, at most BANDS_MAX_TOTAL_BINS in all,
 * and the length exactly what the counts say. Returns FW_OK or FW_ERR_INVALID_ARG.
 */
int32_t msg_bands_check(const uint8_t *bands, uint16_t len);

#endif /* SWARMFW_MSG_H */
