/*
 * The link layer (see swarmfw/link.h): outbox, inbox, unicast retries, broadcast repair by
 * repetition or NACK, listen before talk. No radio, no HAL calls, no allocation.
 */
#include "swarmfw/link.h"

#include <stddef.h>
#include <string.h>

#include "swarmfw/hal.h"
#include "swarmfw/msg.h"
#include "swarmfw/status.h"

_Static_assert(LINK_COPY_MAX_BYTES == MSG_SINGLE_MAX_BYTES, "one-fragment messages are copied");
_Static_assert(LINK_PACKET_MAX_BYTES == FRAG_PACKET_MAX_BYTES, "a link packet is a fragment");
_Static_assert(FRAG_SLOTS < 255 && LINK_OUTBOX_ENTRIES < 255, "indices fit a byte");
_Static_assert(LINK_COPY_MAX_BYTES <= FRAG_DATA_MAX_BYTES - FRAG_CRC_BYTES,
	       "a copied message is one fragment, never NACK-repaired: copy and next share memory");

#define LINK_MAGIC 0x4C494E4Bu /* "LINK" */
#define INFLIGHT_NONE 0u
#define INFLIGHT_OUT 1u
#define INFLIGHT_NACK 2u
#define NEVER HAL_WAKE_NEVER
#define PRNG_DEFAULT_SEED 0x9E3779B9u
#define NACK_FAIL_RETRY_US 2000u /* a NACK that got no ack is tried again this soon */

/* ---- small helpers ---------------------------------------------------------------------------- */

static uint32_t prng_next(struct link *l)
{
	/* xorshift32 (Marsaglia 2003): full period 2^32 - 1 over non-zero states */
	uint32_t x = l->prng;
	x ^= x << 13;
	x ^= x >> 17;
	x ^= x << 5;
	l->prng = x;
	return x;
}

static uint32_t prng_below(struct link *l, uint32_t n)
{
	return n == 0u ? 0u : prng_next(l) % n;
}

static bool mask_has(const uint8_t *mask, uint8_t i)
{
	return (mask[i / 8u] & (uint8_t)(1u << (i % 8u))) != 0u;
}

static void mask_clear_bit(uint8_t *mask, uint8_t i)
{
	mask[i / 8u] = (uint8_t)(mask[i / 8u] & ~(1u << (i % 8u)));
}

static void mask_fill(uint8_t *mask, uint8_t count)
{
	memset(mask, 0, FRAG_MASK_BYTES);
	for (uint8_t i = 0; i < count; i++) {
		mask[i / 8u] = (uint8_t)(mask[i / 8u] | (1u << (i % 8u)));
	}
}

/* Lowest set bit below count, or -1. */
static int32_t mask_first(const uint8_t *mask, uint8_t count)
{
	for (uint8_t i = 0; i < count; i++) {
		if (mask_has(mask, i)) {
			return i;
		}
	}
	return -1;
}

static uint64_t min_u64(uint64_t a, uint64_t b)
{
	return a < b ? a : b;
}

static bool valid(const struct link *l)
{
	return l != NULL && l->magic == LINK_MAGIC;
}

static bool out_active(const struct link_out *e)
{
	return e->state == LINK_MSG_QUEUED || e->state == LINK_MSG_SENDING ||
	       e->state == LINK_MSG_REPAIR_WAIT;
}

static bool out_large(const struct link_out *e)
{
	return e->tx.count > FRAG_SMALL_FRAGMENTS_MAX;
}

/* ---- configuration ---------------------------------------------------------------------------- */

void link_config_default(struct link_config *cfg)
{
	if (cfg == NULL) {
		return;
	}
	*cfg = (struct link_config){
		.repair = LINK_REPAIR_NACK,
		.repeat_count = 2u,
		.nack_rounds_max = 32u,
		.nacks_max = 16u,
		.unicast_retries = 3u,
		.backoff_exp_max = 5u,
		.backoff_slot_us = 250u,
		.reassembly_timeout_us = 300000u,
		.dup_window_us = 10000000u,
		.nack_delay_us = 3000u,
		.nack_jitter_us = 12000u,
		.nack_retry_us = 40000u,
		.nack_window_us = 60000u,
		.floor_us = 100000u,
		.start_spread_us = 100000u,
	};
}

static const char *config_bad_field(const struct link_config *c)
{
	if (c->repair > LINK_REPAIR_NACK) {
		return "repair";
	}
	if (c->repeat_count < 1u || c->repeat_count > 8u) {
		return "repeat_count";
	}
	if (c->nack_rounds_max > 64u) {
		return "nack_rounds_max";
	}
	if (c->nacks_max < 1u || c->nacks_max > 32u) {
		return "nacks_max";
	}
	if (c->unicast_retries > 15u) {
		return "unicast_retries";
	}
	if (c->backoff_exp_max > 10u) {
		return "backoff_exp_max";
	}
	if (c->backoff_slot_us < 1u || c->backoff_slot_us > 10000u) {
		return "backoff_slot_us";
	}
	if (c->reassembly_timeout_us < 1000u || c->reassembly_timeout_us > 60000000u) {
		return "reassembly_timeout_us";
	}
	if (c->dup_window_us < 1000u || c->dup_window_us > 600000000u) {
		return "dup_window_us";
	}
	if (c->nack_delay_us < 100u || c->nack_delay_us > 1000000u) {
		return "nack_delay_us";
	}
	if (c->nack_jitter_us > 1000000u) {
		return "nack_jitter_us";
	}
	if (c->nack_retry_us < 1000u || c->nack_retry_us > 10000000u) {
		return "nack_retry_us";
	}
	if (c->nack_window_us < 1000u || c->nack_window_us > 10000000u) {
		return "nack_window_us";
	}
	if (c->floor_us > 10000000u) {
		return "floor_us";
	}
	if (c->start_spread_us > 10000000u) {
		return "start_spread_us";
	}
	return NULL;
}

int32_t link_config_check(const struct link_config *cfg, const char **bad_field)
{
	if (cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	const char *bad = config_bad_field(cfg);
	if (bad_field != NULL) {
		*bad_field = bad;
	}
	return bad == NULL ? FW_OK : FW_ERR_CONFIG;
}

int32_t link_init(struct link *l, const struct link_config *cfg, uint8_t self_id, uint32_t seed)
{
	if (l == NULL || cfg == NULL || self_id == LINK_DEST_BROADCAST) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t rc = link_config_check(cfg, NULL);
	if (rc != FW_OK) {
		return rc;
	}
	memset(l, 0, sizeof(*l));
	rc = frag_reassembler_init(&l->rx, cfg->reassembly_timeout_us, cfg->dup_window_us);
	if (rc != FW_OK) {
		return rc;
	}
	l->cfg = *cfg;
	l->self_id = self_id;
	l->prng = seed != 0u ? seed : PRNG_DEFAULT_SEED;
	(void)prng_next(l);
	/* A random first id: a rebooted sender does not reuse the ids its receivers remember. */
	l->next_message_id = (uint8_t)(prng_next(l) >> 24);
	l->taken_slot = FRAG_SLOT_NONE;
	for (uint32_t i = 0; i < FRAG_SLOTS; i++) {
		l->nack[i].at_us = NEVER;
	}
	l->magic = LINK_MAGIC;
	return FW_OK;
}

/* ---- outbox ----------------------------------------------------------------------------------- */

static int32_t out_entry_free(const struct link *l)
{
	int32_t pick = -1;
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		const struct link_out *e = &l->out[i];
		if (e->state == LINK_MSG_FREE) {
			return (int32_t)i;
		}
		/* a finished entry keeps its outcome until it is reused, the oldest first */
		if (!out_active(e) && (pick < 0 || (int32_t)(e->order - l->out[pick].order) < 0)) {
			pick = (int32_t)i;
		}
	}
	return pick;
}

int32_t link_send(struct link *l, uint8_t dest, const uint8_t *msg, uint16_t len, uint64_t now_us,
		  uint8_t *message_id)
{
	(void)now_us;
	if (l == NULL || msg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (!valid(l)) {
		return FW_ERR_STATE;
	}
	uint8_t type;
	int32_t rc = msg_type_get(msg, len, &type);
	if (rc != FW_OK) {
		return rc;
	}
	if (dest == l->self_id || len > FRAG_MESSAGE_MAX_BYTES) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t slot = out_entry_free(l);
	if (slot < 0) {
		return FW_ERR_NO_MEMORY;
	}
	struct link_out *e = &l->out[slot];
	*e = (struct link_out){.dest = dest, .order = l->next_order++, .wait_until_us = 0u};
	const uint8_t *source = msg;
	if (len <= LINK_COPY_MAX_BYTES) {
		memcpy(e->u.copy, msg, len);
		source = e->u.copy;
	}
	uint8_t count;
	(void)frag_fragment_count(len, &count);
	/* NACK needs a fragment to arrive: a one-fragment broadcast is repeated instead. */
	uint8_t flags = (dest == LINK_DEST_BROADCAST && l->cfg.repair == LINK_REPAIR_NACK &&
			 count > 1u)
				? FRAG_FLAG_REPAIR
				: 0u;
	uint8_t id = l->next_message_id;
	rc = frag_tx_begin(&e->tx, type, l->self_id, id, flags, source, len);
	if (rc != FW_OK) {
		e->state = LINK_MSG_FREE;
		return rc;
	}
	l->next_message_id++;
	mask_fill(e->todo, e->tx.count);
	if (out_large(e) && l->cfg.start_spread_us > 0u) {
		/* Robots that finish their records together would start their large messages
		 * together, each before hearing the others' (the floor only holds a node that heard
		 * one): a random start lets the first one be heard. */
		e->wait_until_us = now_us + prng_below(l, l->cfg.start_spread_us);
	}
	e->state = LINK_MSG_QUEUED;
	l->stats.messages_queued++;
	if (message_id != NULL) {
		*message_id = id;
	}
	return FW_OK;
}

int32_t link_message_state(const struct link *l, uint8_t message_id, uint32_t *state)
{
	if (!valid(l) || state == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t pick = -1;
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		const struct link_out *e = &l->out[i];
		if (e->state != LINK_MSG_FREE && e->tx.message_id == message_id &&
		    (pick < 0 || (int32_t)(e->order - l->out[pick].order) > 0)) {
			pick = (int32_t)i;
		}
	}
	if (pick < 0) {
		return FW_ERR_NOT_FOUND;
	}
	*state = l->out[pick].state;
	return FW_OK;
}

int32_t link_message_id_reserve(struct link *l, uint8_t *message_id)
{
	if (!valid(l) || message_id == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*message_id = l->next_message_id++;
	return FW_OK;
}

static void out_finish(struct link *l, struct link_out *e, uint8_t state)
{
	e->state = state;
	if (state == LINK_MSG_DONE) {
		l->stats.messages_done++;
	} else {
		l->stats.messages_failed++;
	}
}

/* The end of a broadcast round: another round, a wait for NACKs, or done. */
static void out_round_end(struct link *l, struct link_out *e, uint64_t now_us)
{
	if ((e->tx.flags & FRAG_FLAG_REPAIR) != 0u) {
		e->state = LINK_MSG_REPAIR_WAIT;
		e->wait_until_us = now_us + l->cfg.nack_window_us;
		/* what was NACKed while this round went out is the next round's */
		memcpy(e->todo, e->u.next, FRAG_MASK_BYTES);
		memset(e->u.next, 0, FRAG_MASK_BYTES);
		if (mask_first(e->todo, e->tx.count) >= 0) {
			e->wait_until_us = min_u64(e->wait_until_us,
						   now_us + l->cfg.nack_jitter_us + LINK_NACK_GATHER_US);
		}
		return;
	}
	e->round++;
	if (e->dest == LINK_DEST_BROADCAST && l->cfg.repair != LINK_REPAIR_NONE &&
	    e->round < l->cfg.repeat_count) {
		mask_fill(e->todo, e->tx.count);
		return;
	}
	out_finish(l, e, LINK_MSG_DONE);
}

/* A NACK for one of this node's messages. */
static void nack_apply(struct link *l, const struct msg_nack *n, uint64_t now_us)
{
	l->stats.nacks_received++;
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		struct link_out *e = &l->out[i];
		if ((e->state != LINK_MSG_SENDING && e->state != LINK_MSG_REPAIR_WAIT) ||
		    e->tx.message_id != n->target_message_id || e->tx.count != n->count ||
		    (e->tx.flags & FRAG_FLAG_REPAIR) == 0u) {
			continue;
		}
		if (e->round >= l->cfg.nack_rounds_max) {
			break; /* out of rounds: counted late below */
		}
		/* While a round goes out its todo only shrinks: a NACKed fragment not still to come
		 * in this round waits for the next (see link.h). */
		uint8_t *mask = e->state == LINK_MSG_SENDING ? e->u.next : e->todo;
		for (uint32_t b = 0; b < FRAG_MASK_BYTES; b++) {
			uint8_t add = e->state == LINK_MSG_SENDING ? (uint8_t)(n->missing[b] & ~e->todo[b])
								   : n->missing[b];
			mask[b] = (uint8_t)(mask[b] | add);
		}
		if (e->state == LINK_MSG_REPAIR_WAIT) {
			/* gather the other receivers' NACKs, then repair */
			e->wait_until_us = min_u64(e->wait_until_us,
						   now_us + l->cfg.nack_jitter_us + LINK_NACK_GATHER_US);
		}
		return;
	}
	l->stats.nacks_late++;
}

/* ---- timers ----------------------------------------------------------------------------------- */

/* When a receiver NACKs, after nack_delay_us (or a failed NACK): its own slot of the jitter
 * window, by node id, and a random point in it. Receivers of one broadcast all saw its last
 * fragment at one instant; slots keep their NACKs (and the chips' auto-retransmits, which
 * repeat a collision ARD after ARD) apart. */
static uint64_t nack_offset_us(struct link *l)
{
	uint32_t slot_us = l->cfg.nack_jitter_us / LINK_NACK_SLOTS;

	return (uint64_t)(l->self_id % LINK_NACK_SLOTS) * slot_us + prng_below(l, slot_us + 1u);
}

static void nack_timer_disarm(struct link *l, uint8_t slot)
{
	l->nack[slot].at_us = NEVER;
}

static bool nack_timer_live(const struct link *l, uint32_t slot)
{
	const struct frag_slot *s = &l->rx.slots[slot];
	return l->nack[slot].at_us != NEVER && s->state == FRAG_SLOT_ASSEMBLING &&
	       (s->flags & FRAG_FLAG_REPAIR) != 0u && l->nack[slot].sent < l->cfg.nacks_max;
}

/* A fragment already held of a message still assembling: its sender is repairing for others
 * and cannot hear a NACK while it transmits (half duplex, and an unacked NACK is tried again
 * and again). The NACK waits until the sender has been quiet as long as after a new one. */
static void nack_postpone(struct link *l, uint8_t sender_id, uint8_t message_id, uint64_t now_us)
{
	for (uint32_t i = 0; i < FRAG_SLOTS; i++) {
		const struct frag_slot *s = &l->rx.slots[i];
		if (s->sender_id != sender_id || s->message_id != message_id || !nack_timer_live(l, i)) {
			continue;
		}
		uint64_t at_us = now_us + l->cfg.nack_delay_us + nack_offset_us(l);
		l->nack[i].at_us = at_us > l->nack[i].at_us ? at_us : l->nack[i].at_us;
	}
}

static void timers_run(struct link *l, uint64_t now_us)
{
	struct frag_result res;
	(void)frag_expire(&l->rx, now_us, &res);
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		struct link_out *e = &l->out[i];
		if (e->state != LINK_MSG_REPAIR_WAIT || now_us < e->wait_until_us) {
			continue;
		}
		if (mask_first(e->todo, e->tx.count) < 0) {
			out_finish(l, e, LINK_MSG_DONE);
		} else {
			e->round++;
			e->state = LINK_MSG_SENDING;
			e->wait_until_us = 0u;
		}
	}
}

/* The outbox entry whose packet goes next, or -1: the fewest fragments first (a one-packet
 * reply does not wait behind a band record), then the oldest. One large message at a time,
 * and none started under another node's floor (see link.h). */
static int32_t out_pick(struct link *l, uint64_t now_us, uint64_t *next_us)
{
	bool large_active = false;
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		const struct link_out *e = &l->out[i];
		if ((e->state == LINK_MSG_SENDING || e->state == LINK_MSG_REPAIR_WAIT) &&
		    out_large(e)) {
			large_active = true;
		}
	}
	bool floor = l->floor_until_us > now_us;
	int32_t pick = -1;
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		const struct link_out *e = &l->out[i];
		if (e->state == LINK_MSG_REPAIR_WAIT) {
			*next_us = min_u64(*next_us, e->wait_until_us);
			continue;
		}
		if (e->state != LINK_MSG_QUEUED && e->state != LINK_MSG_SENDING) {
			continue;
		}
		if (e->state == LINK_MSG_QUEUED && out_large(e) && (large_active || floor)) {
			if (!large_active) {
				*next_us = min_u64(*next_us, l->floor_until_us);
				l->stats.floor_holds++;
			}
			continue;
		}
		if (e->wait_until_us > now_us) {
			*next_us = min_u64(*next_us, e->wait_until_us); /* a unicast retry's backoff */
			continue;
		}
		if (pick < 0) {
			pick = (int32_t)i;
			continue;
		}
		const struct link_out *p = &l->out[pick];
		if (e->tx.count < p->tx.count ||
		    (e->tx.count == p->tx.count && (int32_t)(e->order - p->order) < 0)) {
			pick = (int32_t)i;
		}
	}
	return pick;
}

/* A reassembly slot whose NACK is due, or -1; *next_us gets the earliest pending one. */
static int32_t nack_pick(const struct link *l, uint64_t now_us, uint64_t *next_us)
{
	int32_t pick = -1;
	for (uint32_t i = 0; i < FRAG_SLOTS; i++) {
		if (!nack_timer_live(l, i)) {
			continue;
		}
		if (l->nack[i].at_us <= now_us) {
			if (pick < 0 || l->nack[i].at_us < l->nack[pick].at_us) {
				pick = (int32_t)i;
			}
		} else {
			*next_us = min_u64(*next_us, l->nack[i].at_us);
		}
	}
	return pick;
}

static uint64_t timers_next(const struct link *l)
{
	uint64_t next = NEVER;
	(void)frag_next_expiry(&l->rx, &next);
	return next;
}

int32_t link_poll(struct link *l, uint64_t now_us, uint64_t *wake_us)
{
	if (!valid(l) || wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	timers_run(l, now_us);
	uint64_t next = timers_next(l);
	bool sendable = nack_pick(l, now_us, &next) >= 0;
	sendable = out_pick(l, now_us, &next) >= 0 || sendable;
	if (sendable && l->inflight_kind == INFLIGHT_NONE) {
		next = l->backoff_until_us > now_us ? l->backoff_until_us : now_us;
	}
	*wake_us = next;
	return FW_OK;
}

/* ---- sending ---------------------------------------------------------------------------------- */

static int32_t nack_build(struct link *l, uint8_t slot, struct link_packet *out)
{
	struct frag_missing miss;
	int32_t rc = frag_missing_get(&l->rx, slot, &miss);
	if (rc != FW_OK) {
		return rc;
	}
	struct msg m = {.type = MSG_TYPE_NACK};
	m.u.nack.target_sender = miss.sender_id;
	m.u.nack.target_message_id = miss.message_id;
	m.u.nack.count = miss.count;
	memcpy(m.u.nack.missing, miss.missing, sizeof(m.u.nack.missing));
	uint8_t buf[MSG_SINGLE_MAX_BYTES];
	uint16_t len;
	rc = msg_pack(&m, buf, sizeof(buf), &len);
	if (rc != FW_OK) {
		return rc;
	}
	struct frag_tx tx;
	rc = frag_tx_begin(&tx, MSG_TYPE_NACK, l->self_id, l->next_message_id, 0u, buf, len);
	if (rc == FW_OK) {
		rc = frag_tx_fragment(&tx, 0u, out->data, sizeof(out->data), &out->len);
	}
	if (rc != FW_OK) {
		return rc;
	}
	l->next_message_id++;
	out->dest = miss.sender_id;
	out->ack = 1u;
	return FW_OK;
}

/* What is due now: the NACK (>= 0) or the outbox entry (>= 0) to send, FW_OK; else
 * FW_ERR_NOT_FOUND or FW_ERR_BUSY (a backoff runs) with *wake_us. Runs the timers. */
static int32_t due_pick(struct link *l, uint64_t now_us, int32_t *nack, int32_t *entry,
			uint64_t *wake_us)
{
	timers_run(l, now_us);
	uint64_t next = timers_next(l);
	*nack = nack_pick(l, now_us, &next);
	*entry = out_pick(l, now_us, &next);
	if (*nack < 0 && *entry < 0) {
		*wake_us = next;
		return FW_ERR_NOT_FOUND;
	}
	if (now_us < l->backoff_until_us) {
		*wake_us = l->backoff_until_us;
		return FW_ERR_BUSY;
	}
	return FW_OK;
}

int32_t link_packet_due(struct link *l, uint64_t now_us, uint64_t *wake_us)
{
	int32_t nack;
	int32_t entry;

	if (!valid(l) || wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*wake_us = NEVER;
	if (l->inflight_kind != INFLIGHT_NONE) {
		return FW_ERR_STATE;
	}
	return due_pick(l, now_us, &nack, &entry, wake_us);
}

int32_t link_next_packet(struct link *l, uint64_t now_us, bool channel_busy,
			 struct link_packet *out, uint64_t *wake_us)
{
	int32_t nack;
	int32_t entry;

	if (!valid(l) || out == NULL || wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*wake_us = NEVER;
	if (l->inflight_kind != INFLIGHT_NONE) {
		return FW_ERR_STATE;
	}
	int32_t rc = due_pick(l, now_us, &nack, &entry, wake_us);
	if (rc != FW_OK) {
		return rc;
	}
	if (channel_busy) {
		if (l->backoff_exp < l->cfg.backoff_exp_max) {
			l->backoff_exp++;
		}
		uint32_t slots = 1u + prng_below(l, 1u << l->backoff_exp);
		l->backoff_until_us = now_us + (uint64_t)slots * l->cfg.backoff_slot_us;
		l->stats.backoffs++;
		*wake_us = l->backoff_until_us;
		return FW_ERR_BUSY;
	}
	if (nack >= 0) {
		int32_t rc = nack_build(l, (uint8_t)nack, out);
		if (rc != FW_OK) {
			nack_timer_disarm(l, (uint8_t)nack);
			*wake_us = now_us;
			return FW_ERR_NOT_FOUND;
		}
		l->inflight_kind = INFLIGHT_NACK;
		l->inflight_index = (uint8_t)nack;
	} else {
		struct link_out *e = &l->out[entry];
		int32_t index = mask_first(e->todo, e->tx.count);
		/* out_pick() only picks entries with something to send: todo is never empty here */
		int32_t rc = frag_tx_fragment(&e->tx, (uint8_t)index, out->data, sizeof(out->data),
					      &out->len);
		if (rc != FW_OK) {
			out_finish(l, e, LINK_MSG_FAILED);
			*wake_us = now_us;
			return FW_ERR_NOT_FOUND;
		}
		if (e->state == LINK_MSG_SENDING && (e->round > 0u || e->attempts > 0u)) {
			l->stats.copies_sent++;
		}
		e->state = LINK_MSG_SENDING;
		out->dest = e->dest;
		out->ack = e->dest == LINK_DEST_BROADCAST ? 0u : 1u;
		l->inflight_kind = INFLIGHT_OUT;
		l->inflight_index = (uint8_t)entry;
		l->inflight_fragment = (uint8_t)index;
	}
	l->stats.packets_sent++;
	l->backoff_exp = 0u;
	return FW_OK;
}

static void backoff_start(struct link *l, uint64_t now_us)
{
	if (l->backoff_exp < l->cfg.backoff_exp_max) {
		l->backoff_exp++;
	}
	uint32_t slots = 1u + prng_below(l, 1u << l->backoff_exp);
	l->backoff_until_us = now_us + (uint64_t)slots * l->cfg.backoff_slot_us;
}

int32_t link_tx_done(struct link *l, int32_t status, uint64_t now_us)
{
	if (!valid(l)) {
		return FW_ERR_INVALID_ARG;
	}
	uint8_t kind = l->inflight_kind;
	if (kind == INFLIGHT_NONE) {
		return FW_ERR_STATE;
	}
	l->inflight_kind = INFLIGHT_NONE;
	if (kind == INFLIGHT_NACK) {
		struct link_nack_timer *t = &l->nack[l->inflight_index];
		t->sent++;
		l->stats.nacks_sent++;
		if (status != FW_OK) {
			l->stats.unicast_failures++;
		}
		t->at_us = now_us + (status == FW_OK ? l->cfg.nack_retry_us
						     : NACK_FAIL_RETRY_US + nack_offset_us(l));
		return FW_OK;
	}
	struct link_out *e = &l->out[l->inflight_index];
	uint8_t index = l->inflight_fragment;
	if (e->state != LINK_MSG_SENDING) {
		return FW_OK; /* aborted while in flight (link_abort): nothing left to account */
	}
	/* A send that failed did not put the fragment on the air, broadcast or not: it is not
	 * counted as sent, and the fragment is tried again (a broadcast has no ack to wait for,
	 * so only a failure of the radio itself gets here). */
	if (status != FW_OK) {
		l->stats.unicast_failures++;
		e->attempts++;
		if (e->attempts > l->cfg.unicast_retries) {
			out_finish(l, e, LINK_MSG_FAILED);
			return FW_OK;
		}
		backoff_start(l, now_us);
		e->wait_until_us = l->backoff_until_us;
		return FW_OK;
	}
	e->attempts = 0u;
	mask_clear_bit(e->todo, index);
	if (mask_first(e->todo, e->tx.count) < 0) {
		out_round_end(l, e, now_us);
	}
	return FW_OK;
}

/* ---- aborting --------------------------------------------------------------------------------- */

static bool out_abort(struct link *l, struct link_out *e)
{
	if (!out_active(e)) {
		return false;
	}
	out_finish(l, e, LINK_MSG_FAILED);
	return true;
}

int32_t link_abort(struct link *l, uint8_t message_id)
{
	if (!valid(l)) {
		return FW_ERR_INVALID_ARG;
	}
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		struct link_out *e = &l->out[i];
		if (e->tx.message_id == message_id && out_abort(l, e)) {
			return FW_OK;
		}
	}
	return FW_ERR_NOT_FOUND;
}

int32_t link_abort_all(struct link *l, uint32_t *aborted)
{
	uint32_t n = 0u;

	if (!valid(l)) {
		return FW_ERR_INVALID_ARG;
	}
	for (uint32_t i = 0; i < LINK_OUTBOX_ENTRIES; i++) {
		n += out_abort(l, &l->out[i]) ? 1u : 0u;
	}
	for (uint32_t i = 0; i < FRAG_SLOTS; i++) {
		nack_timer_disarm(l, (uint8_t)i); /* no NACK can go out either */
	}
	if (aborted != NULL) {
		*aborted = n;
	}
	return FW_OK;
}

/* ---- receiving -------------------------------------------------------------------------------- */

static void message_complete(struct link *l, const struct frag_result *res)
{
	uint8_t type;
	nack_timer_disarm(l, res->slot);
	if (msg_type_get(res->message, res->message_len, &type) != FW_OK || type != res->type) {
		l->stats.messages_refused++;
		(void)frag_release(&l->rx, res->slot);
		return;
	}
	l->stats.messages_received++;
}

/* A NACK packet, handled at once and never through a slot (a full inbox cannot stop a
 * repair). NACKs for other nodes are dropped. */
static int32_t nack_receive(struct link *l, const uint8_t *pkt, uint8_t len, uint64_t now_us)
{
	struct frag_result res;
	struct msg m;
	if (frag_single_check(pkt, len, &res) != FW_OK ||
	    msg_parse(res.message, res.message_len, &m) != FW_OK || m.type != MSG_TYPE_NACK) {
		l->stats.messages_refused++;
		return FW_ERR_INVALID_ARG;
	}
	if (m.u.nack.target_sender == l->self_id) {
		nack_apply(l, &m.u.nack, now_us);
	}
	return FW_OK;
}

int32_t link_receive(struct link *l, const uint8_t *pkt, uint8_t len, uint64_t now_us)
{
	if (!valid(l) || pkt == NULL || len == 0u || len > LINK_PACKET_MAX_BYTES) {
		return FW_ERR_INVALID_ARG;
	}
	l->stats.packets_received++;
	if (len >= 2u && pkt[1] == l->self_id) {
		l->stats.packets_foreign++; /* our own id: an echo or a misconfigured node */
		return FW_ERR_INVALID_ARG;
	}
	if (pkt[0] == 0u || pkt[0] > MSG_TYPE_DETECTION_MAP) {
		l->stats.packets_foreign++;
		return FW_ERR_NOT_SUPPORTED;
	}
	if (pkt[0] == MSG_TYPE_NACK) {
		return nack_receive(l, pkt, len, now_us);
	}
	struct frag_result res;
	int32_t rc = frag_receive(&l->rx, pkt, len, now_us, &res);
	if (l->cfg.floor_us != 0u && len >= FRAG_HEADER_BYTES && rc != FW_ERR_INVALID_ARG &&
	    pkt[4] > FRAG_SMALL_FRAGMENTS_MAX) {
		/* another node's large message is on the air: hold ours (a valid fragment, stored,
		 * duplicate or refused for want of a slot) */
		if (l->floor_until_us <= now_us) {
			/* one draw per floor: a maximum over the draws of every fragment heard would
			 * end every waiting node's floor at nearly the same instant */
			l->floor_jitter_us = prng_below(l, l->cfg.floor_us + 1u);
		}
		uint64_t until = now_us + l->cfg.floor_us + l->floor_jitter_us;
		if (until > l->floor_until_us) {
			l->floor_until_us = until;
		}
	}
	if ((res.events & FRAG_EVENT_STORED) != 0u && (res.flags & FRAG_FLAG_REPAIR) != 0u) {
		struct link_nack_timer *t = &l->nack[res.slot];
		t->at_us = now_us + l->cfg.nack_delay_us + nack_offset_us(l);
		t->sent = 0u; /* progress */
	} else if ((res.events & FRAG_EVENT_DUPLICATE) != 0u && len >= FRAG_HEADER_BYTES) {
		nack_postpone(l, pkt[1], pkt[2], now_us);
	}
	if ((res.events & FRAG_EVENT_COMPLETE) != 0u) {
		message_complete(l, &res);
	}
	return rc;
}

/* ---- inbox ------------------------------------------------------------------------------------ */

int32_t link_inbox_release(struct link *l)
{
	if (!valid(l)) {
		return FW_ERR_INVALID_ARG;
	}
	if (l->taken_slot != FRAG_SLOT_NONE) {
		(void)frag_release(&l->rx, l->taken_slot);
		l->taken_slot = FRAG_SLOT_NONE;
	}
	return FW_OK;
}

int32_t link_inbox_take(struct link *l, struct link_message *out)
{
	if (!valid(l) || out == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	(void)link_inbox_release(l);
	struct frag_result res;
	int32_t rc = frag_ready_next(&l->rx, &res);
	if (rc != FW_OK) {
		return rc;
	}
	l->taken_slot = res.slot;
	*out = (struct link_message){
		.sender_id = res.sender_id,
		.type = res.type,
		.message_id = res.message_id,
		.slot = res.slot,
		.len = res.message_len,
		.rx_us = l->rx.slots[res.slot].last_us,
		.data = res.message,
	};
	return FW_OK;
}

int32_t link_stats_get(const struct link *l, struct link_stats *stats)
{
	if (!valid(l) || stats == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*stats = l->stats;
	(void)frag_stats_get(&l->rx, &stats->frag);
	return FW_OK;
}
