/*
 * Pack and parse the swarm protocol's messages (see swarmfw/msg.h for every wire format).
 *
 * One checker per type serves both directions: msg_pack() checks the struct with it before it
 * writes a byte, msg_parse() reads the fields and checks them with the same function, so what
 * one side may send is exactly what the other side accepts.
 */
#include "swarmfw/msg.h"

#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "swarmfw/bands.h"
#include "swarmfw/frag.h"
#include "swarmfw/status.h"

_Static_assert(MSG_MAX_BYTES == FRAG_MESSAGE_MAX_BYTES, "a message is what fragments carry");
_Static_assert(MSG_SINGLE_MAX_BYTES == FRAG_DATA_MAX_BYTES - FRAG_CRC_BYTES,
	       "one fragment carries the message and its CRC");
_Static_assert(MSG_BAND_RECORD_MAX_BYTES == MSG_BAND_RECORD_PREFIX_BYTES + BANDS_PACKED_MAX_BYTES,
	       "a band record message is its prefix and a packed record");
_Static_assert(MSG_BAND_RECORD_MAX_BYTES <= MSG_MAX_BYTES, "a band record fits a message");
_Static_assert(MSG_SAMPLE_PREFIX_BYTES + 2 * MSG_SAMPLE_MODES_MAX <= MSG_SINGLE_MAX_BYTES,
	       "a sample fits one fragment");
_Static_assert(MSG_POSITION_REPLY_BYTES <= MSG_SINGLE_MAX_BYTES, "a reply fits one fragment");
_Static_assert(MSG_NACK_PREFIX_BYTES + MSG_NACK_MASK_MAX_BYTES <= MSG_SINGLE_MAX_BYTES,
	       "a NACK fits one fragment");
_Static_assert(MSG_NACK_MASK_MAX_BYTES * 8 >= FRAG_FRAGMENTS_MAX, "the NACK mask covers a message");
_Static_assert(MSG_MAP_PREFIX_BYTES + MSG_MAP_MAX_CELLS / 8 <= MSG_MAX_BYTES,
	       "a detection map bitmap fits a message");
_Static_assert(MSG_TYPE_DETECTION_MAP < MSG_TYPE_MAX, "room for more types");

#define SAMPLE_START_MAX_US 0xFFFFFFFFFFFFull /* u48 */
#define HEADING_MIN_CDEG (-18000)
#define HEADING_MAX_CDEG 17999
#define BANDS_VERSION 1u /* bands.h packed format; mirrors bands_record_unpack()'s checks (see test) */
#define BANDS_LOG2_NFFT_MAX 15u

/* ---- little-endian access ---------------------------------------------------------------------- */

static void put_u16(uint8_t *p, uint16_t v)
{
	p[0] = (uint8_t)v;
	p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
	for (uint32_t i = 0; i < 4u; i++) {
		p[i] = (uint8_t)(v >> (8u * i));
	}
}

static void put_u64(uint8_t *p, uint64_t v, uint32_t bytes)
{
	for (uint32_t i = 0; i < bytes; i++) {
		p[i] = (uint8_t)(v >> (8u * i));
	}
}

static uint16_t get_u16(const uint8_t *p)
{
	return (uint16_t)((uint16_t)p[0] | (uint16_t)((uint16_t)p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
	uint32_t v = 0;
	for (uint32_t i = 0; i < 4u; i++) {
		v |= (uint32_t)p[i] << (8u * i);
	}
	return v;
}

static uint64_t get_u64(const uint8_t *p, uint32_t bytes)
{
	uint64_t v = 0;
	for (uint32_t i = 0; i < bytes; i++) {
		v |= (uint64_t)p[i] << (8u * i);
	}
	return v;
}

/* ---- field checks (shared by pack and parse) --------------------------------------------------- */

static bool heartbeat_ok(const struct msg_heartbeat *m)
{
	return m->battery_percent <= 100u || m->battery_percent == 255u;
}

static bool position_reply_ok(const struct msg_position_reply *m)
{
	return m->heading_cdeg >= HEADING_MIN_CDEG && m->heading_cdeg <= HEADING_MAX_CDEG &&
	       m->x_mm >= -MSG_POSITION_MM_MAX && m->x_mm <= MSG_POSITION_MM_MAX &&
	       m->y_mm >= -MSG_POSITION_MM_MAX && m->y_mm <= MSG_POSITION_MM_MAX;
}

static bool sample_ok(const struct msg_sample *m)
{
	return m->start_us <= SAMPLE_START_MAX_US && m->modes >= 1u &&
	       m->modes <= MSG_SAMPLE_MODES_MAX;
}

static uint16_t mask_bytes(uint8_t count)
{
	return (uint16_t)((count + 7u) / 8u);
}

static bool nack_ok(const struct msg_nack *m)
{
	if (m->count == 0u || m->count > FRAG_FRAGMENTS_MAX) {
		return false;
	}
	uint16_t n = mask_bytes(m->count);
	bool any = false;
	for (uint16_t i = 0; i < n; i++) {
		any = any || m->missing[i] != 0u;
	}
	/* no bit at or above count: the last byte keeps only count % 8 low bits */
	uint8_t tail_bits = (uint8_t)(m->count % 8u);
	if (tail_bits != 0u && (m->missing[n - 1u] >> tail_bits) != 0u) {
		return false;
	}
	return any;
}

static uint16_t map_data_bytes_expected(const struct msg_detection_map *m, bool *ok)
{
	*ok = true;
	if (m->encoding == MSG_MAP_BITMAP) {
		return (uint16_t)((m->cell_count + 7u) / 8u);
	}
	if (m->encoding != MSG_MAP_RUNS) {
		*ok = false;
	}
	return 0u; /* runs: checked by map_runs_ok */
}

static bool map_runs_ok(const uint8_t *data, uint16_t data_len, uint16_t cell_count)
{
	if (data_len == 0u || data_len % 2u != 0u) {
		return false;
	}
	uint32_t sum = 0;
	for (uint16_t k = 0; k < data_len / 2u; k++) {
		uint16_t run = get_u16(&data[2u * k]);
		if (run == 0u && k != 0u) {
			return false; /* only the first (not flagged) run may be empty */
		}
		sum += run;
		if (sum > cell_count) {
			return false;
		}
	}
	return sum == cell_count;
}

static bool map_ok(const struct msg_detection_map *m)
{
	uint32_t cells = (uint32_t)m->cells_x * m->cells_y;
	if (m->cells_x == 0u || m->cells_y == 0u || m->cell_count == 0u ||
	    m->cell_count > MSG_MAP_MAX_CELLS || m->first_cell >= cells ||
	    m->cell_count > cells - m->first_cell || m->data == NULL) {
		return false;
	}
	bool ok;
	uint16_t want = map_data_bytes_expected(m, &ok);
	if (!ok) {
		return false;
	}
	if (m->encoding == MSG_MAP_BITMAP) {
		if (m->data_len != want) {
			return false;
		}
		uint8_t tail_bits = (uint8_t)(m->cell_count % 8u);
		return tail_bits == 0u || (m->data[want - 1u] >> tail_bits) == 0u;
	}
	return (uint32_t)MSG_MAP_PREFIX_BYTES + m->data_len <= MSG_MAX_BYTES &&
	       map_runs_ok(m->data, m->data_len, m->cell_count);
}

int32_t msg_bands_check(const uint8_t *bands, uint16_t len)
{
	if (bands == NULL || len < BANDS_PACKED_HEADER_BYTES || bands[0] != BANDS_VERSION ||
	    bands[1] == 0u || bands[1] > BANDS_MAX || bands[2] > BANDS_LOG2_NFFT_MAX) {
		return FW_ERR_INVALID_ARG;
	}
	uint32_t count = bands[1];
	uint32_t half = (1u << bands[2]) / 2u + 1u;
	if (len < BANDS_PACKED_HEADER_BYTES + BANDS_PACKED_BAND_HEADER_BYTES * count) {
		return FW_ERR_INVALID_ARG;
	}
	uint32_t total = 0;
	const uint8_t *p = &bands[BANDS_PACKED_HEADER_BYTES];
	for (uint32_t b = 0; b < count; b++, p += BANDS_PACKED_BAND_HEADER_BYTES) {
		uint32_t first = get_u16(p);
		uint32_t bins = get_u16(p + 2);
		if (bins == 0u || bins > BANDS_MAX_BINS_PER_BAND || first + bins > half) {
			return FW_ERR_INVALID_ARG;
		}
		total += bins;
	}
	if (total > BANDS_MAX_TOTAL_BINS ||
	    len != BANDS_PACKED_HEADER_BYTES + BANDS_PACKED_BAND_HEADER_BYTES * count +
			   BANDS_PACKED_BIN_BYTES * total) {
		return FW_ERR_INVALID_ARG;
	}
	return FW_OK;
}

static bool band_record_ok(const struct msg_band_record *m)
{
	return m->bands != NULL && m->bands_len <= BANDS_PACKED_MAX_BYTES &&
	       msg_bands_check(m->bands, m->bands_len) == FW_OK;
}

static bool type_defined(uint8_t type)
{
	return type >= MSG_TYPE_HEARTBEAT && type <= MSG_TYPE_DETECTION_MAP;
}

/* ---- pack ------------------------------------------------------------------------------------- */

/* Size of the packed message, or 0 when a field is out of range. */
static uint16_t packed_size(const struct msg *m)
{
	switch (m->type) {
	case MSG_TYPE_HEARTBEAT:
		return heartbeat_ok(&m->u.heartbeat) ? MSG_HEARTBEAT_BYTES : 0u;
	case MSG_TYPE_POSITION_REQUEST:
		return MSG_POSITION_REQUEST_BYTES;
	case MSG_TYPE_POSITION_REPLY:
		return position_reply_ok(&m->u.position_reply) ? MSG_POSITION_REPLY_BYTES : 0u;
	case MSG_TYPE_TIME_BEACON:
		return MSG_TIME_BEACON_BYTES;
	case MSG_TYPE_BAND_RECORD:
		return band_record_ok(&m->u.band_record)
			       ? (uint16_t)(MSG_BAND_RECORD_PREFIX_BYTES + m->u.band_record.bands_len)
			       : 0u;
	case MSG_TYPE_SAMPLE:
		return sample_ok(&m->u.sample)
			       ? (uint16_t)(MSG_SAMPLE_PREFIX_BYTES + 2u * m->u.sample.modes)
			       : 0u;
	case MSG_TYPE_NACK:
		return nack_ok(&m->u.nack)
			       ? (uint16_t)(MSG_NACK_PREFIX_BYTES + mask_bytes(m->u.nack.count))
			       : 0u;
	case MSG_TYPE_DETECTION_MAP:
		return map_ok(&m->u.detection_map)
			       ? (uint16_t)(MSG_MAP_PREFIX_BYTES + m->u.detection_map.data_len)
			       : 0u;
	default:
		return 0u;
	}
}

static void body_pack(const struct msg *m, uint8_t *b)
{
	switch (m->type) {
	case MSG_TYPE_HEARTBEAT: {
		const struct msg_heartbeat *h = &m->u.heartbeat;
		put_u32(&b[0], h->seq);
		b[4] = h->state;
		b[5] = h->battery_percent;
		put_u16(&b[6], h->records_held);
		break;
	}
	case MSG_TYPE_POSITION_REQUEST:
		put_u16(&b[0], m->u.position_request.seq);
		break;
	case MSG_TYPE_POSITION_REPLY: {
		const struct msg_position_reply *r = &m->u.position_reply;
		b[0] = r->robot_id;
		put_u16(&b[1], r->seq);
		put_u32(&b[3], (uint32_t)r->x_mm);
		put_u32(&b[7], (uint32_t)r->y_mm);
		put_u16(&b[11], (uint16_t)r->heading_cdeg);
		put_u64(&b[13], r->fix_us, 8u);
		break;
	}
	case MSG_TYPE_TIME_BEACON:
		put_u64(&b[0], m->u.time_beacon.swarm_us, 8u);
		put_u16(&b[8], m->u.time_beacon.seq);
		break;
	case MSG_TYPE_BAND_RECORD: {
		const struct msg_band_record *r = &m->u.band_record;
		if (r->bands != &b[18]) {
			memmove(&b[18], r->bands, r->bands_len); /* before the prefix: may overlap */
		}
		put_u64(&b[0], r->start_us, 8u);
		put_u32(&b[8], (uint32_t)r->x_mm);
		put_u32(&b[12], (uint32_t)r->y_mm);
		put_u16(&b[16], r->record_seq);
		break;
	}
	case MSG_TYPE_SAMPLE: {
		const struct msg_sample *s = &m->u.sample;
		put_u16(&b[0], s->sample_index);
		put_u64(&b[2], s->start_us, 6u);
		put_u16(&b[8], (uint16_t)s->x_mm);
		put_u16(&b[10], (uint16_t)s->y_mm);
		b[12] = (uint8_t)s->exp;
		b[13] = s->modes;
		for (uint32_t i = 0; i < s->modes; i++) {
			put_u16(&b[14u + 2u * i], (uint16_t)s->mant[i]);
		}
		break;
	}
	case MSG_TYPE_NACK: {
		const struct msg_nack *n = &m->u.nack;
		b[0] = n->target_sender;
		b[1] = n->target_message_id;
		b[2] = n->count;
		memcpy(&b[3], n->missing, mask_bytes(n->count));
		break;
	}
	case MSG_TYPE_DETECTION_MAP: {
		const struct msg_detection_map *d = &m->u.detection_map;
		if (d->data != &b[12]) {
			memmove(&b[12], d->data, d->data_len); /* before the prefix: may overlap */
		}
		put_u16(&b[0], d->cells_x);
		put_u16(&b[2], d->cells_y);
		put_u32(&b[4], d->first_cell);
		put_u16(&b[8], d->cell_count);
		b[10] = d->encoding;
		b[11] = 0u;
		break;
	}
	default:
		break;
	}
}

int32_t msg_pack(const struct msg *m, uint8_t *buf, uint16_t cap, uint16_t *len)
{
	if (m == NULL || buf == NULL || len == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (!type_defined(m->type)) {
		return FW_ERR_NOT_SUPPORTED;
	}
	uint16_t size = packed_size(m);
	if (size == 0u) {
		return FW_ERR_INVALID_ARG;
	}
	if (size > cap) {
		return FW_ERR_NO_MEMORY;
	}
	body_pack(m, &buf[MSG_HEADER_BYTES]);
	buf[0] = MSG_VERSION;
	buf[1] = m->type;
	*len = size;
	return FW_OK;
}

/* ---- parse ------------------------------------------------------------------------------------ */

int32_t msg_type_get(const uint8_t *buf, uint16_t len, uint8_t *type)
{
	if (buf == NULL || type == NULL || len < MSG_HEADER_BYTES || buf[0] != MSG_VERSION) {
		return FW_ERR_INVALID_ARG;
	}
	if (!type_defined(buf[1])) {
		return FW_ERR_NOT_SUPPORTED;
	}
	*type = buf[1];
	return FW_OK;
}

/* Reads the body of `len` bytes (header excluded) into m; false if a field is out of range. */
static bool body_parse(uint8_t type, const uint8_t *b, uint16_t n, struct msg *m)
{
	switch (type) {
	case MSG_TYPE_HEARTBEAT: {
		struct msg_heartbeat *h = &m->u.heartbeat;
		if (n != MSG_HEARTBEAT_BYTES - MSG_HEADER_BYTES) {
			return false;
		}
		h->seq = get_u32(&b[0]);
		h->state = b[4];
		h->battery_percent = b[5];
		h->records_held = get_u16(&b[6]);
		return heartbeat_ok(h);
	}
	case MSG_TYPE_POSITION_REQUEST:
		if (n != MSG_POSITION_REQUEST_BYTES - MSG_HEADER_BYTES) {
			return false;
		}
		m->u.position_request.seq = get_u16(&b[0]);
		return true;
	case MSG_TYPE_POSITION_REPLY: {
		struct msg_position_reply *r = &m->u.position_reply;
		if (n != MSG_POSITION_REPLY_BYTES - MSG_HEADER_BYTES) {
			return false;
		}
		r->robot_id = b[0];
		r->seq = get_u16(&b[1]);
		r->x_mm = (int32_t)get_u32(&b[3]);
		r->y_mm = (int32_t)get_u32(&b[7]);
		r->heading_cdeg = (int16_t)get_u16(&b[11]);
		r->fix_us = get_u64(&b[13], 8u);
		return position_reply_ok(r);
	}
	case MSG_TYPE_TIME_BEACON:
		if (n != MSG_TIME_BEACON_BYTES - MSG_HEADER_BYTES) {
			return false;
		}
		m->u.time_beacon.swarm_us = get_u64(&b[0], 8u);
		m->u.time_beacon.seq = get_u16(&b[8]);
		return true;
	case MSG_TYPE_BAND_RECORD: {
		struct msg_band_record *r = &m->u.band_record;
		uint16_t prefix = MSG_BAND_RECORD_PREFIX_BYTES - MSG_HEADER_BYTES;
		if (n < prefix) {
			return false;
		}
		r->start_us = get_u64(&b[0], 8u);
		r->x_mm = (int32_t)get_u32(&b[8]);
		r->y_mm = (int32_t)get_u32(&b[12]);
		r->record_seq = get_u16(&b[16]);
		r->bands = &b[prefix];
		r->bands_len = (uint16_t)(n - prefix);
		return band_record_ok(r);
	}
	case MSG_TYPE_SAMPLE: {
		struct msg_sample *s = &m->u.sample;
		uint16_t prefix = MSG_SAMPLE_PREFIX_BYTES - MSG_HEADER_BYTES;
		if (n < prefix) {
			return false;
		}
		s->sample_index = get_u16(&b[0]);
		s->start_us = get_u64(&b[2], 6u);
		s->x_mm = (int16_t)get_u16(&b[8]);
		s->y_mm = (int16_t)get_u16(&b[10]);
		s->exp = (int8_t)b[12];
		s->modes = b[13];
		if (!sample_ok(s) || n != prefix + 2u * s->modes) {
			return false;
		}
		for (uint32_t i = 0; i < s->modes; i++) {
			s->mant[i] = (int16_t)get_u16(&b[prefix + 2u * i]);
		}
		return true;
	}
	case MSG_TYPE_NACK: {
		struct msg_nack *k = &m->u.nack;
		uint16_t prefix = MSG_NACK_PREFIX_BYTES - MSG_HEADER_BYTES;
		if (n < prefix) {
			return false;
		}
		k->target_sender = b[0];
		k->target_message_id = b[1];
		k->count = b[2];
		if (k->count == 0u || k->count > FRAG_FRAGMENTS_MAX ||
		    n != prefix + mask_bytes(k->count)) {
			return false;
		}
		memcpy(k->missing, &b[prefix], mask_bytes(k->count));
		return nack_ok(k);
	}
	case MSG_TYPE_DETECTION_MAP: {
		struct msg_detection_map *d = &m->u.detection_map;
		uint16_t prefix = MSG_MAP_PREFIX_BYTES - MSG_HEADER_BYTES;
		if (n < prefix || b[11] != 0u) {
			return false;
		}
		d->cells_x = get_u16(&b[0]);
		d->cells_y = get_u16(&b[2]);
		d->first_cell = get_u32(&b[4]);
		d->cell_count = get_u16(&b[8]);
		d->encoding = b[10];
		d->data = &b[prefix];
		d->data_len = (uint16_t)(n - prefix);
		return map_ok(d);
	}
	default:
		return false;
	}
}

int32_t msg_parse(const uint8_t *buf, uint16_t len, struct msg *m)
{
	if (m == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	memset(m, 0, sizeof(*m));
	uint8_t type;
	int32_t rc = msg_type_get(buf, len, &type);
	if (rc != FW_OK) {
		return rc;
	}
	if (len > MSG_MAX_BYTES ||
	    !body_parse(type, &buf[MSG_HEADER_BYTES], (uint16_t)(len - MSG_HEADER_BYTES), m)) {
		memset(m, 0, sizeof(*m));
		return FW_ERR_INVALID_ARG;
	}
	m->type = type;
	return FW_OK;
}
